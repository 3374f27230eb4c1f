"""kmdkl_racing.realtime: a node's threads at SCHED_FIFO, back to normal, and its children at normal priority.

What changes scheduling runs in a child process, so the test process itself stays at normal priority.
"""
import json
import os
import subprocess
import sys
import textwrap

from kmdkl_racing import realtime

CHILD = textwrap.dedent("""
    import json, os, subprocess, sys, threading
    from kmdkl_racing import realtime

    def policy(thread=0):
        return os.sched_getscheduler(thread), os.sched_getparam(thread).sched_priority

    started, release = threading.Event(), threading.Event()
    ids = {}

    def worker(name):
        ids[name] = threading.get_native_id()
        started.set()
        release.wait()

    before = threading.Thread(target=worker, args=("before",))
    before.start()
    started.wait()
    granted, line = realtime.request(int(sys.argv[1]))
    started.clear()
    after = threading.Thread(target=worker, args=("after",))
    after.start()
    started.wait()
    report = {"granted": granted, "line": line, "main": policy(), "before": policy(ids["before"]),
              "after": policy(ids["after"]), "describe": realtime.describe()}
    with realtime.normal_priority():
        report["inside"] = policy()
        report["child"] = int(subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
                                             capture_output=True, text=True, check=True).stdout)
    report["restored"] = policy()
    realtime.set_normal()
    report["reverted"] = [policy(), policy(ids["before"]), policy(ids["after"])]
    release.set()
    print(json.dumps(report))
""")


def run_child(priority: int) -> dict:
    done = subprocess.run([sys.executable, "-c", CHILD, str(priority)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_fifo_for_every_thread_then_normal_again_or_the_reason_it_was_refused():
    report = run_child(5)
    normal = [os.SCHED_OTHER, 0]
    assert report["reverted"] == [normal] * 3
    if realtime.refusal(5) is None:
        fifo = [os.SCHED_FIFO, 5]
        assert report["granted"] and report["line"] == "SCHED_FIFO priority 5" == report["describe"]
        # the thread that existed before and the one started after, too
        assert report["main"] == report["before"] == report["after"] == fifo
        # a child started inside normal_priority() is not real-time; the thread's priority comes back after it
        assert report["inside"] == normal and report["child"] == os.SCHED_OTHER
        assert report["restored"] == fifo
    else:
        assert not report["granted"] and "refused" in report["line"]
        assert report["main"] == report["before"] == report["after"] == normal


def test_priority_zero_is_normal_scheduling_and_changes_nothing():
    report = run_child(0)
    assert report["granted"] and report["line"] == realtime.NORMAL + ": realtime_priority is 0"
    assert report["main"] == report["before"] == report["after"] == [os.SCHED_OTHER, 0]
    assert report["describe"] == realtime.NORMAL


def test_a_priority_out_of_range_is_refused_with_the_range_and_leaves_normal_priority():
    low, high = realtime.fifo_range()
    granted, line = realtime.request(high + 1)
    assert not granted
    assert "must be in %d..%d" % (low, high) in line and line.startswith(realtime.NORMAL)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
