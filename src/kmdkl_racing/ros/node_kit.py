"""What every node does the same way: start (a node that cannot do its job refuses with the reason),
a timer whose callback's errors never end it and that keeps the diagnostics going, real-time
priority, and its release at shutdown.

Needs rospy (the only module of `ros` that does: the nodes' common start-up, not message
conversions); the nodes' own logic stays in ROS-free classes.
"""
import rospy

from .. import realtime
from ..errors import InputError


def run_node(name: str, make, label: str = None) -> None:
    """init_node(`name`), build the node with `make()` (an InputError: logfatal with the reason, exit
    1), then hand it the main thread: its `run()` where it has one (a node pacing itself), else spin."""
    label = label or name
    rospy.init_node(name)
    try:
        node = make()
    except InputError as error:
        rospy.logfatal("%s: %s; not starting", label, error)
        raise SystemExit(1)
    run = getattr(node, "run", None)
    if callable(run):
        run()
    else:
        rospy.spin()


def guarded_timer(label: str, rate: float, work, updater=None) -> rospy.Timer:
    """A timer at `rate` Hz calling `work()`, then `updater.update()`: an exception in either is logged
    (throttled), never raised (it would end rospy's timer thread for good). `reset`: a clock that
    jumps back does not end it either."""
    def tick(_event):
        try:
            work()
        except Exception as error:  # noqa: BLE001
            if not rospy.is_shutdown():
                rospy.logerr_throttle(1.0, "%s: tick failed: %r", label, error)
        if updater is None:
            return
        try:
            updater.update()
        except Exception as error:  # noqa: BLE001
            rospy.logerr_throttle(1.0, "%s: diagnostics failed: %r", label, error)

    return rospy.Timer(rospy.Duration(1.0 / rate), tick, reset=True)


def request_priority(label: str, priority: int) -> str:
    """Every thread of the node at SCHED_FIFO `priority` (0: normal scheduling; `realtime.request`), logged
    (a warning when refused), back to normal at shutdown; what it got, for the diagnostics."""
    granted, scheduling = realtime.request(priority)
    (rospy.loginfo if granted else rospy.logwarn)("%s: scheduling %s", label, scheduling)
    rospy.on_shutdown(realtime.set_normal)
    return scheduling
