"""Real-time scheduling (SCHED_FIFO) of a node's threads, as a car's control loops run.

Why: on two cores shared by a car's nodes (and in simulation by the other car's and the
simulator) a computation at normal priority waits behind whatever else is runnable when it
wakes. In `make demo` at real time the prediction's p99 was 20-31 ms at normal priority and
10.5-14 ms with the estimator, the MPCC and the predictor at FIFO priorities 30 / 20 / 10
(config/nodes.yaml: rate-monotonic, the faster loop first), the simulator and the tools at
normal priority (docs/design/realtime.md, "Real-time scheduling"; results/realtime/).

Every thread of the process gets the priority, not only the one that computes: a callback
thread left at normal priority could hold the GIL while it waits for a core. Threads started
later inherit it from the thread that starts them; a child process does too, so work that
starts one (the MPCC's compiler) runs inside `normal_priority()`. SCHED_FIFO needs root or an
rtprio limit (/etc/security/limits.conf); without either the node runs at normal priority
and says so.
"""
import os
import threading
from contextlib import contextmanager
from typing import Optional, Tuple

NORMAL = "normal (SCHED_OTHER)"


def _thread_ids():
    return [int(name) for name in os.listdir("/proc/self/task")]


def _set_every_thread(policy: int, priority: int) -> None:
    param = os.sched_param(priority)
    for thread in _thread_ids():
        try:
            os.sched_setscheduler(thread, policy, param)
        except ProcessLookupError:  # the thread ended meanwhile
            continue


def fifo_range() -> Tuple[int, int]:
    """The SCHED_FIFO priorities this system accepts (1..99 on Linux)."""
    return os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)


def set_fifo(priority: int) -> None:
    """Every thread of this process SCHED_FIFO at `priority`. ValueError outside `fifo_range()`;
    PermissionError without root or an rtprio limit (the process is left at normal priority)."""
    low, high = fifo_range()
    if not low <= priority <= high:
        raise ValueError("a SCHED_FIFO priority must be in %d..%d, got %d" % (low, high, priority))
    try:
        _set_every_thread(os.SCHED_FIFO, priority)
    except OSError:
        _set_every_thread(os.SCHED_OTHER, 0)
        raise


def set_normal() -> None:
    """Every thread of this process back at normal priority (at shutdown, so that a node that
    takes a while to stop does not hold a core at real-time priority)."""
    _set_every_thread(os.SCHED_OTHER, 0)


def request(priority: int) -> Tuple[bool, str]:
    """Apply a node's `realtime_priority` setting (0: normal scheduling). Returns whether the
    request was granted and a line for the node's log and diagnostics; a priority that cannot
    be had leaves the node at normal priority, with the reason in the line."""
    if priority == 0:
        return True, NORMAL + ": realtime_priority is 0"
    try:
        set_fifo(priority)
    except (ValueError, OSError) as error:
        return False, "%s: SCHED_FIFO priority %d refused (%s); see docs/design/realtime.md (real-time scheduling)" % (
            NORMAL, priority, error)
    return True, describe()


def refusal(priority: int) -> Optional[str]:
    """Why this process may not use SCHED_FIFO `priority` (None: it may), tried on a thread of its own."""
    outcome = []

    def attempt():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as error:
            outcome.append(str(error))

    probe = threading.Thread(target=attempt, name="realtime-probe")
    probe.start()
    probe.join()
    return outcome[0] if outcome else None


def describe() -> str:
    """The calling thread's scheduling, e.g. "SCHED_FIFO priority 20"."""
    policy = os.sched_getscheduler(0)
    if policy == os.SCHED_FIFO:
        return "SCHED_FIFO priority %d" % os.sched_getparam(0).sched_priority
    if policy == os.SCHED_RR:
        return "SCHED_RR priority %d" % os.sched_getparam(0).sched_priority
    return NORMAL


@contextmanager
def normal_priority():
    """The calling thread at normal priority inside the block, restored after it: a child
    process started inside (a compiler) does not inherit the real-time priority."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    if policy == os.SCHED_OTHER:
        yield
        return
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    try:
        yield
    finally:
        os.sched_setscheduler(0, policy, param)
