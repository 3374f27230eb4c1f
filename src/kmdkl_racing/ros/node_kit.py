"""What every node does the same way: start (a node that cannot do its job refuses with the reason),
a timer whose callback's errors never end it and that keeps the diagnostics going, real-time
priority, and its release at shutdown; the checked subscriptions of its inputs (only the expected
publishers, at most so fast: `CheckedInputs`, decided by the ROS-free `input_guard`) and the watch on
the ROS master (`master_watch`: the master dying, coming back, restarted; registered again).

Needs rospy (the only module of `ros` that does: the nodes' common start-up, not message
conversions); the nodes' own logic stays in ROS-free classes.
"""
import sys
import threading
import time
import xmlrpc.client
from typing import Callable, Dict, Optional, Sequence

import rosgraph
import rospy

from .. import realtime
from ..errors import InputError
from . import master_watch, topics
from .input_guard import ERROR, OK, Drop, InputGuard, describe, input_rules
from .params import namespace_car_id


START_WAIT = 5.0  # s a starting node waits for the master before it gives up (then roslaunch respawns it)


def run_node(name: str, make, label: str = None) -> None:
    """init_node(`name`), build the node with `make()` (an InputError: logfatal with the reason, exit
    1), then hand it the main thread: its `run()` where it has one (a node pacing itself), else spin.
    Without a master (it died and roslaunch respawned this node) it says so within START_WAIT s and exits;
    it sets ~diagnostic_period where nothing did and watches the master (`watch_master`)."""
    label = label or name
    uri = rosgraph.get_master_uri()
    # without a master rospy.init_node retries for two minutes and then fails: a node respawned after the
    # master died says so at once and exits (roslaunch respawns it again; docs/network-safety.md)
    deadline = time.monotonic() + START_WAIT
    while master_pid(uri, "/" + name) is None:
        if time.monotonic() >= deadline:
            sys.stderr.write("%s: cannot reach the ROS master at %s; not starting. Restart the master, then the "
                             "launch files (docs/network-safety.md)\n" % (label, uri))
            raise SystemExit(1)
        time.sleep(0.5)
    try:
        rospy.init_node(name)
    except rospy.ROSInitException as error:  # the master died meanwhile
        sys.stderr.write("%s: cannot reach the ROS master at %s (%s); not starting. Restart the master, then the "
                         "launch files (docs/network-safety.md)\n" % (label, uri, error))
        raise SystemExit(1)
    pin_diagnostic_period()
    watch_master(label)
    try:
        node = make()
    except InputError as error:
        rospy.logfatal("%s: %s; not starting", label, error)
        raise SystemExit(1)
    except OSError as error:  # the master died while the node was reading its parameters
        if master_pid(rosgraph.get_master_uri(), rospy.get_caller_id()) is not None:
            raise
        rospy.logfatal("%s: lost the ROS master at %s while starting (%s); not starting. Restart the master, then "
                       "the launch files (docs/network-safety.md)", label, rosgraph.get_master_uri(), error)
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


# --- the master -----------------------------------------------------------------------------------

def pin_diagnostic_period(default: float = 1.0) -> None:
    """diagnostic_updater reads ~diagnostic_period four times a second with rospy.get_param_cached, which
    caches a parameter that is set but asks the master again and again for one that is not: with the
    master gone, every update would raise (and a node whose loop calls it would die). Set it, to
    diagnostic_updater's default, where nothing set it; call after init_node, while the master answers."""
    if not rospy.has_param("~diagnostic_period"):
        rospy.set_param("~diagnostic_period", default)


_WATCH: Optional[master_watch.MasterWatch] = None


class _TimeoutTransport(xmlrpc.client.Transport):
    def __init__(self, timeout: float):
        super().__init__()
        self.timeout = timeout

    def make_connection(self, host):
        connection = super().make_connection(host)
        connection.timeout = self.timeout
        return connection


def _master(uri: str) -> xmlrpc.client.ServerProxy:
    """The master's XML-RPC API with a timeout (rospy's has none: a master gone from the Wi-Fi would hang it)."""
    return xmlrpc.client.ServerProxy(uri, transport=_TimeoutTransport(master_watch.TIMEOUT))


def master_pid(uri: str, caller: str) -> Optional[int]:
    """The master's pid, None when it does not answer within master_watch.TIMEOUT s."""
    try:
        code, _, pid = _master(uri).getPid(caller)
        return int(pid) if code == 1 else None
    except Exception:  # noqa: BLE001 (refused, timed out, reset: not there)
        return None


def register_again(uri: str) -> int:
    """Register every publication, subscription and service of this node with the master at `uri` (a
    restarted master knows none of them), and connect the subscriptions to the publishers it names; the
    number registered. The existing connections are kept (rospy keeps a connection it has)."""
    from rospy.impl.registration import RegManager, get_registration_listeners, get_service_manager, \
        get_topic_manager

    master, caller, node_uri = _master(uri), rospy.get_caller_id(), rospy.core.get_node_uri()
    topics, services = get_topic_manager(), get_service_manager()
    managers = [listener for listener in get_registration_listeners().listeners if isinstance(listener, RegManager)]
    registered = 0
    for name, data_type in topics.get_publications():
        master.registerPublisher(caller, name, data_type, node_uri)
        registered += 1
    for name, data_type in topics.get_subscriptions():
        code, _, publishers = master.registerSubscriber(caller, name, data_type, node_uri)
        registered += 1
        if code == 1:
            for manager in managers:
                manager.publisher_update(name, publishers)
    for name, service_uri in services.get_services():
        master.registerService(caller, name, service_uri, node_uri)
        registered += 1
    return registered


def watch_master(label: str) -> master_watch.MasterWatch:
    """Look at the master every master_watch.PERIOD s (a daemon thread, wall time): log when it stops
    answering (the node races on with its connections), comes back, or is another master (register
    this node again); `master_status()` is its part of the diagnostics. One watch per process."""
    global _WATCH
    if _WATCH is not None:
        return _WATCH
    uri, caller = rosgraph.get_master_uri(), rospy.get_caller_id()
    watch = _WATCH = master_watch.MasterWatch(uri)
    watch.observe(time.monotonic(), master_pid(uri, caller))

    def run():
        while not rospy.is_shutdown():
            time.sleep(master_watch.PERIOD)
            event = watch.observe(time.monotonic(), master_pid(uri, caller))
            if event == master_watch.LOST:
                rospy.logerr("%s: the ROS master at %s does not answer: racing on with the existing connections; "
                             "a node that dies now cannot restart and a lost input stays lost (the car then stops, "
                             "saying why). Operator: docs/network-safety.md", label, uri)
            elif event == master_watch.BACK:
                rospy.logwarn("%s: the ROS master at %s answers again after %.0f s (the same master: nothing to redo)",
                              label, uri, watch.last_outage)
            elif event == master_watch.RESTARTED:
                try:
                    count = register_again(uri)
                except Exception as error:  # noqa: BLE001 (it died again: the next look retries)
                    rospy.logerr("%s: a restarted ROS master at %s: registering again failed: %r", label, uri, error)
                    watch.pid = None  # try again at the next answer
                    continue
                rospy.logwarn("%s: the ROS master at %s was restarted: registered this node's %d topics and services "
                              "again; its parameter server is empty: restart the launch files before the next heat "
                              "(docs/network-safety.md)", label, uri, count)

    threading.Thread(target=run, name="master_watch", daemon=True).start()
    return watch


def master_status():
    """(level, message, values) of the master as this node sees it; OK and nothing without a watch."""
    if _WATCH is None:
        return OK, "", []
    return _WATCH.report(time.monotonic())


# --- the inputs -----------------------------------------------------------------------------------

def other_car() -> Optional[str]:
    """The other car's name for the allow-lists' {other}: ~other, else the other of ego/opp of this node's
    namespace, else None (an allow-list naming {other} is then refused, asking for ~other)."""
    other = rospy.get_param("~other", None)
    if other:
        return str(other).strip("/")
    try:
        return topics.other_car(namespace_car_id(rospy.get_namespace()))
    except ValueError:
        return None


class CheckedInputs:
    """A node's subscriptions behind its allow-lists and rate limits (config/nodes.yaml: the node's
    `inputs`, decided by input_guard.InputGuard), and their diagnostics task (`status`, with the
    master's state): a message from a publisher not on an input's list, or over its rate, never
    reaches the node's callback. The first message of an intruder (or of a rate-limited spell) is
    logged and updates the diagnostics at once (`updater`), so they name it within the second.

    The subscriptions take the raw bytes (rospy.AnyMsg) and deserialize only what is admitted: a
    dropped message costs the node rospy's receipt and a look-up, not its deserialization (60 us for
    a TrajectoryPrediction: 12 % of a core at 2 kHz). The publisher's type is checked from its
    connection header instead of rospy's handshake (a publisher of another type is dropped, counted)."""

    def __init__(self, label: str, section: dict, expected: Sequence[str], other: Optional[str] = None,
                 updater=None, where: str = None):
        self.label, self.updater = label, updater
        rules = input_rules(section, expected, where or "config/nodes.yaml: %s: inputs" % label,
                            rospy.get_namespace(), other)
        self.guard = InputGuard(rules)
        self.subscribers: Dict[str, rospy.Subscriber] = {}
        self.wrong_type: Dict[tuple, int] = {}

    def subscribe(self, key: str, topic: str, message_type, callback: Callable, queue_size: int,
                  callback_args=None) -> rospy.Subscriber:
        """rospy.Subscriber(topic, ...) for input `key` whose messages reach `callback` (with
        `callback_args` when given) only from an allowed publisher within the input's rate."""
        if key not in self.guard.rules:
            raise InputError("%s: no rule for input %r in its inputs setting (it has %s)"
                             % (self.label, key, sorted(self.guard.rules)))
        resolved = rospy.resolve_name(topic)
        with self.guard.lock:
            self.guard.topics[key] = resolved
        guard, clock = self.guard, rospy.get_time

        md5sum = message_type._md5sum

        def checked(raw):
            header = getattr(raw, "_connection_header", None) or {}
            publisher = header.get("callerid", "") or "(no callerid)"
            with guard.lock:
                drop = guard.admit(key, publisher, clock())
            if drop is not None:
                self._dropped(drop, resolved)
                return
            if header.get("md5sum", md5sum) not in (md5sum, "*"):
                self._wrong_type(resolved, publisher, header.get("type", "?"), message_type._type)
                return
            message = message_type()
            try:
                message.deserialize(raw._buff)
            except Exception as error:  # noqa: BLE001 (genpy raises DeserializationError, struct.error, ...)
                rospy.logwarn_throttle(1.0, "%s: dropped %s from %s: cannot deserialize it (%r)", self.label,
                                       resolved, publisher, error)
                return
            message._connection_header = header
            if callback_args is None:
                callback(message)
            else:
                callback(message, callback_args)

        subscriber = rospy.Subscriber(topic, rospy.AnyMsg, checked, queue_size=queue_size)
        self.subscribers[key] = subscriber
        return subscriber

    def _dropped(self, drop: Drop, topic: str) -> None:
        if drop.reason == "intruder":
            if drop.first:
                rospy.logerr("%s: dropping %s from %s: not an expected publisher of it (allowed: %s)", self.label,
                             topic, describe(drop.publisher), " ".join(self.guard.rules[drop.input].publishers))
            else:
                rospy.logerr_throttle(5.0, "%s: dropping %s from %s (not an expected publisher)", self.label, topic,
                                      describe(drop.publisher))
        elif drop.first:
            rospy.logwarn("%s: rate limiting %s from %s: faster than its %.0f Hz limit", self.label, topic,
                          describe(drop.publisher), self.guard.rules[drop.input].max_rate)
        else:
            rospy.logwarn_throttle(5.0, "%s: rate limiting %s from %s", self.label, topic, describe(drop.publisher))
        if drop.first and self.updater is not None:
            try:
                self.updater.force_update()
            except Exception as error:  # noqa: BLE001 (shutting down)
                rospy.logdebug("%s: diagnostics update failed: %r", self.label, error)

    def _wrong_type(self, topic: str, publisher: str, got: str, expected: str) -> None:
        with self.guard.lock:
            self.wrong_type[(topic, publisher)] = self.wrong_type.get((topic, publisher), 0) + 1
        rospy.logerr_throttle(5.0, "%s: dropping %s from %s: it publishes %s, not %s", self.label, topic, publisher,
                              got, expected)

    def counts(self, reason: str = "intruder") -> Dict[tuple, int]:
        with self.guard.lock:
            return self.guard.dropped(reason)

    def status(self, status):
        """The diagnostics task "network": the inputs' publishers and rates, and the master."""
        with self.guard.lock:
            report = self.guard.report(rospy.get_time())
            wrong = dict(self.wrong_type)
        if wrong:  # another message type on an input: a misconfigured publisher, as bad as an intruder
            text = "; ".join("%s from %s of another type (%d dropped)" % (topic, publisher, count)
                             for (topic, publisher), count in sorted(wrong.items()))
            report.level, report.message = ERROR, (report.message + "; " if report.level > OK else "") + text
            report.values += [("wrong type %s from %s" % item, str(count)) for item, count in sorted(wrong.items())]
        level, message, values = master_status()
        worst = max(report.level, level)
        messages = [text for text, at in ((report.message, report.level), (message, level)) if text and at > OK]
        status.summary(worst, "; ".join(messages) if messages else report.message)
        for key, value in report.values + values:
            status.add(key, value)
        return status

