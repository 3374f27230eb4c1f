#!/usr/bin/env python3
"""rostest node: one simulated race with a scripted sequence of faults and recoveries (docs/operations/faults.md).

Each phase injects one fault mid-race, checks that the diagnostics named it within the contract's
time (0.5 s of sim time), ends it, and measures how long the stack took to report OK again. At
the end: no major collision, no non-finite state reached the simulated cars, every node that was
not killed on purpose still runs in its first process, the killed ones were respawned. The
figures go to $ROS_HOME/race_faults.json and to the output (FAULT lines).
"""
import json
import math
import os
import sys
import threading
import time
import unittest

import dynamic_reconfigure.client
import rospy
import rostest
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import Float64

from kmdkl_racing.msg import TrajectoryPrediction, VehicleCommand

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from fault_tools import DiagnosticsLog, RaceWatch, StateRelay, kill_node, node_pid, sim_sleep  # noqa: E402
from rostest_helpers import Collector, wait_until  # noqa: E402

TRACK_LENGTH = 18.025
DIAGNOSTICS_WITHIN = 0.5      # s of sim time: the contract's time from fault to diagnostics
STARTUP_S, RECOVERY_S = 300.0, 60.0   # wall-clock limits
NODES = ["/sim", "/ego/estimator", "/ego/state_exchange", "/ego/predictor", "/ego/mpcc", "/ego/ackermann_adapter",
         "/ego/lap_timer", "/opp/estimator", "/opp/state_exchange", "/opp/mpcc", "/opp/ackermann_adapter",
         "/opp/lap_timer", "/track_publisher"]
ADAPTER = "ego/ackermann_adapter: ackermann_adapter"
MPCC = "ego/mpcc: mpcc"


class FaultedRace(unittest.TestCase):
    def setUp(self):
        self.diagnostics = DiagnosticsLog()
        self.race = RaceWatch(TRACK_LENGTH)
        self.relay = StateRelay()
        self.plans = {car: Collector("/%s/plan" % car, TrajectoryPrediction) for car in ("ego", "opp")}
        self.predictions = Collector("/ego/opponent/prediction", TrajectoryPrediction)
        self.pose = rospy.Publisher("/ego/tracked_pose", PoseStamped, queue_size=10)
        self.command = rospy.Publisher("/ego/command", VehicleCommand, queue_size=10)
        self.jump_clock = rospy.Publisher("/sim/jump_clock", Float64, queue_size=1)
        self.records, self.failures = [], []

    # ------------------------------------------------------------------ helpers
    def wait_diagnostic(self, mark, name, level, words, since, exact=False, wall=RECOVERY_S, until=math.inf):
        """(sim seconds after `since`, message) of the first matching status after `mark` that arrived
        between `since` and `until` (sim time), or (None, None)."""
        found = []

        def seen():
            item = self.diagnostics.first(mark, name, level, words, exact, between=(since - 1e-6, until))
            if item is not None:
                found.append(item)
            return bool(found)

        wait_until(seen, wall)
        if not found:
            return None, None
        return found[0][0] - since, found[0][3]

    def fault(self, name, inject, expect, duration=1.0, clear=None, recovered=None, clock_jump=0.0):
        """Run one phase; `expect` is [(status name, level, words)], all must come within the
        contract's time (on the new clock after a `clock_jump`); `recovered` (default the ego
        MPCC's OK) ends it."""
        only = rospy.get_param("~only", "")
        if only and name not in only.split(","):  # a subset while developing: ~only:="kill predictor,..."
            return None
        mark, start = self.diagnostics.mark(), rospy.get_time() + clock_jump
        progress = self.race.at("ego")
        inject()
        latencies, messages = [], []
        for status, level, words in expect:
            # after a jump back, what arrived before the checker saw it carries the old clock: not counted
            until = start - clock_jump / 2.0 if clock_jump < 0.0 else math.inf
            latency, message = self.wait_diagnostic(mark, status, level, words, start, wall=max(duration, 1.0) * 10,
                                                    until=until)
            latencies.append(latency)
            messages.append(message)
            if latency is None or latency > DIAGNOSTICS_WITHIN:
                with self.diagnostics.lock:
                    seen = [(round(item[0] - start, 2), item[2], item[3][:80]) for item in self.diagnostics.items[mark:]
                            if status in item[1]][:8]
                self.failures.append("%s: %s %s %s not within %.1f s (after %s s); it said %s" % (
                    name, status, level, words, DIAGNOSTICS_WITHIN, latency, seen))
        sim_sleep(max(duration - (rospy.get_time() - start), 0.0))
        if clear is not None:
            clear()
        ended, end_mark = rospy.get_time(), self.diagnostics.mark()
        status, words = recovered or (MPCC, ())
        recovery, _ = self.wait_diagnostic(end_mark, status, "OK", words, ended, exact=True)
        if recovery is None:
            self.failures.append("%s: %s never OK again" % (name, status))
        record = {"fault": name, "diagnostics_s": latencies, "messages": messages, "recovery_s": recovery,
                  "ego_progress_m": self.race.at("ego") - progress, "majors": len(self.race.majors())}
        self.records.append(record)
        print("FAULT %-28s diagnostics after %s s, OK again %s s after it ended, EV moved %.1f m: %s" % (
            name, ["%.2f" % v if v is not None else "never" for v in latencies],
            "never" if recovery is None else "%.2f" % recovery, record["ego_progress_m"], messages), flush=True)
        sim_sleep(1.0)
        return record

    def kill(self, node):
        pid = kill_node(node)
        self.killed[node] = pid

    def respawned(self, node):
        """Wait until `node` runs again in a new process (the fault's end)."""
        old = self.killed[node]
        self.assertTrue(wait_until(lambda: node_pid(node) not in (None, old), RECOVERY_S), "%s not respawned" % node)

    def nan_poses(self, seconds=1.0):
        end = rospy.get_time() + seconds
        while rospy.get_time() < end and not rospy.is_shutdown():
            message = PoseStamped()
            message.header.stamp = rospy.Time.now()
            message.header.frame_id = "map"
            message.pose.position.x = float("nan")
            message.pose.orientation.w = 1.0
            self.pose.publish(message)
            sim_sleep(0.05)

    def nan_commands(self):
        for _ in range(5):
            message = VehicleCommand(force=float("nan"), steering=float("nan"), speed=float("inf"))
            message.header.stamp = rospy.Time.now()
            self.command.publish(message)
            time.sleep(0.01)

    # ------------------------------------------------------------------ the race
    def test_every_fault_is_seen_shown_and_survived(self):
        self.assertTrue(wait_until(lambda: all(p.items for p in self.plans.values()), STARTUP_S),
                        "the MPCC nodes never published a plan")
        mark = self.diagnostics.mark()
        self.assertIsNotNone(self.wait_diagnostic(mark, MPCC, "OK", (), rospy.get_time(), exact=True)[0],
                             "the ego MPCC never reported OK")
        pids = {node: node_pid(node) for node in NODES}
        self.assertNotIn(None, pids.values(), "nodes missing at the start: %s" % pids)
        self.killed = {}
        sim_sleep(2.0)
        mpcc_client = dynamic_reconfigure.client.Client("/ego/mpcc", timeout=30)

        self.fault("kill predictor", lambda: self.kill("/ego/predictor"),
                   [(MPCC, "WARN", ["CAV from the opponent's state"])], duration=0.5,
                   clear=lambda: self.respawned("/ego/predictor"))
        self.fault("kill EV state_exchange", lambda: self.kill("/ego/state_exchange"),
                   [(MPCC, "WARN", ["opponent input lost"])], duration=0.5,
                   clear=lambda: self.respawned("/ego/state_exchange"))
        self.fault("opponent states 400 ms late", lambda: setattr(self.relay, "mode", "delay"),
                   [("ego/state_exchange", "ERROR", ["stale"]), (MPCC, "WARN", ["opponent input lost"])],
                   duration=2.0, clear=lambda: setattr(self.relay, "mode", None))
        self.fault("opponent from the future", lambda: setattr(self.relay, "mode", "future"),
                   [("ego/state_exchange", "WARN", ["from the future"])], duration=1.0,
                   clear=lambda: setattr(self.relay, "mode", None))
        self.fault("opponent state NaN", lambda: setattr(self.relay, "mode", "nan"),
                   [("ego/state_exchange", "WARN", ["invalid"])], duration=0.5,
                   clear=lambda: setattr(self.relay, "mode", None))
        self.fault("opponent jumps 2 m", lambda: setattr(self.relay, "mode", "jump"),
                   [("ego/state_exchange", "WARN", ["jump"])], duration=0.2,
                   clear=lambda: setattr(self.relay, "mode", None))
        self.fault("every MPCC solve fails 1 s", lambda: mpcc_client.update_configuration({"force_failure": True}),
                   [(MPCC, "ERROR", ["failed solves"])], duration=1.0,
                   clear=lambda: mpcc_client.update_configuration({"force_failure": False}))
        self.fault("NaN pose readings", lambda: threading.Thread(target=self.nan_poses, daemon=True).start(),
                   [("ego/estimator: ego pose", "WARN", ["invalid"])], duration=1.0)
        speed_before = self.race.speed("ego")
        self.fault("NaN commands", self.nan_commands, [(ADAPTER, "ERROR", ["non-finite"])], duration=0.5)
        self.assertEqual(self.race.non_finite, 0, "a non-finite state reached the simulated cars")
        self.fault("kill EV estimator", lambda: self.kill("/ego/estimator"),
                   [(MPCC, "ERROR", ["own state"])], duration=0.3, clear=lambda: self.respawned("/ego/estimator"))
        self.fault("kill EV mpcc", lambda: self.kill("/ego/mpcc"),
                   [("opp/mpcc: mpcc", "WARN", ["CAV from the opponent's state", "opponent input lost"]),
                    (ADAPTER, "ERROR", ["no command"])],
                   duration=0.5, clear=lambda: self.respawned("/ego/mpcc"))
        self.fault("clock jumps back 5 s", lambda: self.jump_clock.publish(Float64(-5.0)),
                   [(MPCC, "WARN", ["the clock jumped by -"])]
                   + [(name, "OK", ()) for name in ("ego/predictor", "ego/estimator", "ego/state_exchange",
                                                    "ego/lap_timer", "ego/ackermann_adapter", "opp/mpcc",
                                                    "opp/estimator", "opp/state_exchange", "sim: sim clock")],
                   duration=0.5, clock_jump=-5.0)

        majors = self.race.majors()
        self.assertEqual(self.race.non_finite, 0, "a non-finite state reached the simulated cars")
        for node, pid in pids.items():
            now = node_pid(node)
            if node in self.killed:
                self.assertNotIn(now, (None, pid), "%s was not respawned" % node)
            elif now != pid:
                self.failures.append("%s died (pid %s -> %s)" % (node, pid, now))
        out = os.path.join(os.environ.get("ROS_HOME", "/tmp"), "race_faults.json")
        with open(out, "w") as handle:
            json.dump({"phases": self.records, "majors": [(m.reasons, m.header.stamp.to_sec()) for m in majors],
                       "failures": self.failures, "speed_before_nan_commands": speed_before}, handle, indent=1)
        self.assertEqual(majors, [], "major collision(s): %s" % [(m.reasons, m.header.stamp.to_sec()) for m in majors])
        self.assertEqual(self.failures, [], "\n".join(self.failures))


if __name__ == "__main__":
    rospy.init_node("race_faults_check")
    rostest.rosrun("kmdkl_racing", "race_faults_check", FaultedRace)
