#!/usr/bin/env python3
"""rostest node: floods of valid-looking messages on the ego's inputs during a simulated race
(docs/network-safety.md).

The flooder (flooder.py, a process of its own named FLOODER) is on the allow-list of every input it
floods (race_flood.test: a buggy node that is trusted, the case the allow-list cannot stop and the
rate limit must). For each input topic in turn it republishes the newest real message of the topic
(relayed to it by this node) at FLOOD_HZ (wall) for FLOOD_S s of wall time, and this node measures, in
sim time over the flood, the rates of the estimators' estimates (100 Hz), the MPCCs' control periods
(20 Hz) and the ego predictor's predictions (10 Hz) as the nodes count them in their diagnostics (what
they published, the periods they ran: not what reached this node, which the flood slows too), and the
missed periods the MPCCs and the predictor count there (overruns). Checked per flood:
- every control rate within TOLERANCE of its nominal rate (see TOLERANCE for why 5 %),
- missed periods at most MISSED_SHARE of the periods, or the baseline's share plus MISSED_MARGIN,
- the `network` diagnostics of each consumer of the topic WARN naming the topic,
- the flood really ran at >= MIN_FLOOD_HZ;
and at the end no node died and no major collision. Figures: $ROS_HOME/race_flood.json, FLOOD lines.
"""
import json
import os
import re
import subprocess
import sys
import time
import unittest

import rospy
import rostest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

from kmdkl_racing.msg import TrajectoryPrediction, VehicleState

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from fault_tools import DiagnosticsLog, RaceWatch, node_pid, sim_sleep  # noqa: E402
from rostest_helpers import Collector, wait_until  # noqa: E402

NAME = "/race_flood_check"
FLOODER = "/race_flood_check_flooder"
HERE = os.path.dirname(os.path.abspath(__file__))
FLOOD_HZ, FLOOD_S = 2000.0, 10.0
# The flood must really be a flood: a Python publisher on the two shared cores reaches ~2 kHz; below
# MIN_FLOOD_HZ the test would not test what it says, and fails.
MIN_FLOOD_HZ = 1500.0
# The flood (the flooder at SCHED_FIFO, the consumers' receive threads at theirs) slows sim_node, a
# normal-priority process, on a loaded machine: the clock then runs slower than real_time_factor (the
# figures give the factor reached); the rates are measured in sim time, over at least MIN_SIM_S.
MIN_SIM_S = 1.0
# Control rates are counted in sim time, the nodes' clock. sim_node runs at normal priority and slows the
# clock when it does not get the CPU, which a flood on a loaded two-core machine does (the figures give the
# real-time factor reached): the test shows the nodes keep their rates on their clock, not what a car,
# whose clock never slows, would do with the load (there the control nodes run at SCHED_FIFO above any
# other node, and a dropped message costs them no deserialization and no callback). The check fails when
# a node falls behind its own clock. 5 % is the target; a tick missed here and there under the
# CI's load (other jobs on the two cores) is within it. A node counts whole periods: over a span of T s of sim time one period more or less is 1/T Hz,
# which the check allows on top (the flood slows the clock: 10 s of flood can be 1.2 s of sim time, where
# one prediction is 8 % of the predictor's 10 Hz).
TOLERANCE = 0.05
# Missed periods (the MPCCs' and the predictor's overruns, counted as their diagnostics count them):
# the target is 1 %; on a loaded CI machine the race misses periods without any flood, so a flood may
# add at most MISSED_MARGIN to the share measured before the floods. Like the rates, the share counts
# whole periods: one missed period in a flood the slowed clock made 2 s of sim time (40 MPCC periods) is
# already 2.5 %, so one period is allowed on top.
MISSED_SHARE, MISSED_MARGIN = 0.01, 0.02
NODES = ["/sim", "/ego/estimator", "/ego/state_exchange", "/ego/predictor", "/ego/mpcc", "/opp/estimator",
         "/opp/state_exchange", "/opp/mpcc"]
# topic, type, the `network` statuses that must WARN naming it (its consumers on the allow-list)
FLOODS = [
    ("/ego/tracked_pose", PoseStamped, ["ego/estimator: network"]),
    ("/ego/imu", Imu, ["ego/estimator: network"]),
    ("/ego/wheel_odom", Odometry, ["ego/estimator: network"]),
    ("/ego/state", VehicleState, ["ego/predictor: network", "ego/mpcc: network"]),
    ("/ego/opponent/state", VehicleState, ["ego/predictor: network", "ego/mpcc: network"]),
    ("/ego/opponent/prediction", TrajectoryPrediction, ["ego/mpcc: network"]),
    ("/ego/plan", TrajectoryPrediction, ["ego/predictor: network", "opp/mpcc: network"]),
    ("/opp/state", VehicleState, ["ego/state_exchange: network", "opp/mpcc: network"]),
]
# label: (the node's diagnostics status, the count it keeps there, nominal Hz)
RATES = {"ego estimator": ("ego/estimator: ego estimate", "published", 100.0),
         "opp estimator": ("opp/estimator: opp estimate", "published", 100.0),
         "ego mpcc": ("ego/mpcc: mpcc", "periods", 20.0),
         "opp mpcc": ("opp/mpcc: mpcc", "periods", 20.0),
         "ego predictor": ("ego/predictor: prediction", "published", 10.0)}
# label: (diagnostics status, nominal Hz of its periods)
MISSED = {"ego mpcc": ("ego/mpcc: mpcc", 20.0), "opp mpcc": ("opp/mpcc: mpcc", 20.0),
          "ego predictor": ("ego/predictor: prediction", 10.0)}


def caller(message):
    return (getattr(message, "_connection_header", None) or {}).get("callerid", "")


def count(values, key):
    """A node's own count: "published" as it is, "periods" the sum of the MPCC's "periods <mode>"."""
    if key == "periods":
        return sum(int(value) for name, value in values.items() if name.startswith("periods "))
    return int(values.get(key, "0"))


def node_rate(diagnostics, name, key, start, end):
    """What the node counted per second of its sim time, from its last status before `start` to its first
    after `end` (its diagnostics come every 0.1 s: the flood's window and at most 0.1 s on each side)."""
    with diagnostics.lock:
        items = [item for item in diagnostics.items if item[1] == name]
    before = [item for item in items if item[0] <= start]
    after = [item for item in items if item[0] >= end]
    if not before or not after or after[0][0] <= before[-1][0]:
        return 0.0, 0.0
    a, b = before[-1], after[0]
    return (count(b[4], key) - count(a[4], key)) / (b[0] - a[0]), b[0] - a[0]


class Latest:
    """The newest real message of a topic (not the flood's copies), relayed to the flooder while it floods."""

    def __init__(self, topic, message_type):
        self.message, self.relaying = None, False
        self.source = "/race_flood/source" + topic
        self.relay = rospy.Publisher(self.source, message_type, queue_size=1)
        rospy.Subscriber(topic, message_type, self._on, queue_size=1)

    def _on(self, message):
        if caller(message) != FLOODER:
            self.message = message
            if self.relaying:
                self.relay.publish(message)


def overruns(values):
    """The total of an MPCC's ("17 (3 % of ...)") or the predictor's ("17") overruns."""
    match = re.match(r"(\d+)", values.get("overruns", ""))
    return int(match.group(1)) if match else 0


class Flooded(unittest.TestCase):
    def missed(self, diagnostics):
        counts = {}
        for label, (name, _) in MISSED.items():
            item = diagnostics.latest(name)
            counts[label] = overruns(item[4]) if item else 0
        return counts

    def window(self, diagnostics, body):
        """Rates and missed periods over `body()` (sim time)."""
        before, start = self.missed(diagnostics), rospy.get_time()
        extra = body()
        end = rospy.get_time()
        sim_sleep(0.3)  # the diagnostics of the window's end (every 0.1 s)
        after = self.missed(diagnostics)
        extra = extra or {}
        # the rates over the flood itself (the flooder's sim times), the missed periods over the whole window
        # (they count a few periods on each side of the flood, per flood period: pessimistic)
        first, last = extra.get("sim_start", start), extra.get("sim_end", end)
        measured = {label: node_rate(diagnostics, name, key, first, last) for label, (name, key, _) in RATES.items()}
        rates = {label: rate for label, (rate, _) in measured.items()}
        spans = {label: span for label, (_, span) in measured.items()}
        missed = {label: (after[label] - before[label]) / max(1.0, MISSED[label][1] * (last - first))
                  for label in MISSED}
        return dict(extra, sim_s=last - first, rates=rates, spans=spans, missed=missed, start=start, end=end)

    def test_floods_leave_the_control_rates(self):
        diagnostics = DiagnosticsLog()
        race = RaceWatch(18.025)
        latest = {topic: Latest(topic, kind) for topic, kind, _ in FLOODS}
        predictions = Collector("/ego/opponent/prediction", TrajectoryPrediction)
        plans = {car: Collector("/%s/plan" % car, TrajectoryPrediction) for car in ("ego", "opp")}
        self.assertTrue(wait_until(lambda: all(p.items for p in plans.values()) and predictions.items, 300.0),
                        "the race did not start")
        self.assertTrue(wait_until(lambda: all(item.message is not None for item in latest.values()), 30.0),
                        "no message yet on %s" % [t for t, item in latest.items() if item.message is None])
        pids = {node: node_pid(node) for node in NODES}
        only = [t for t in rospy.get_param("~topics", "").split(",") if t]
        sim_sleep(2.0)
        baseline = self.window(diagnostics, lambda: time.sleep(FLOOD_S))
        print("FLOOD baseline %s" % json.dumps(baseline), flush=True)
        results, failures = {"baseline": baseline}, []
        for topic, kind, consumers in FLOODS:
            if only and topic not in only:
                continue
            mark = diagnostics.mark()

            def flood(topic=topic, kind=kind, consumers=consumers):
                source = latest[topic]
                source.relaying = True
                try:  # its consumers and this node's Latest
                    run = subprocess.run([sys.executable, os.path.join(HERE, "flooder.py"), topic, kind._type,
                                          source.source, str(FLOOD_HZ), str(FLOOD_S), str(len(consumers) + 1)],
                                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=FLOOD_S + 60.0)
                finally:
                    source.relaying = False
                output = run.stdout.decode(errors="replace")
                try:
                    return json.loads([line for line in output.splitlines() if line.startswith("{")][-1])
                except (ValueError, IndexError):
                    return {"sent": 0, "flood_hz": 0.0, "flooder": output[-1000:]}

            result = self.window(diagnostics, flood)
            warned = {}
            for name in consumers:
                item = diagnostics.first(mark, name, "WARN", [topic + " from " + FLOODER])
                warned[name] = None if item is None else round(item[0] - result["start"], 2)
                if item is None:
                    failures.append("%s: %s did not WARN naming the topic" % (topic, name))
            result["warned_after_s"] = warned
            results[topic] = result
            print("FLOOD %s %s" % (topic, json.dumps(result)), flush=True)
            result["real_time_factor"] = result["sim_s"] / FLOOD_S
            if result["sim_s"] < MIN_SIM_S:
                failures.append("%s: the sim clock moved only %.2f s during the flood: no rate to measure"
                                % (topic, result["sim_s"]))
            if result["flood_hz"] < MIN_FLOOD_HZ:
                failures.append("%s: flooded at only %.0f Hz" % (topic, result["flood_hz"]))
            for label, (_, _, nominal) in RATES.items():
                rate, span = result["rates"][label], result["spans"][label]
                if span <= 0.0 or abs(rate - nominal) > TOLERANCE * nominal + 1.0 / span:
                    failures.append("%s: %s at %.1f Hz (nominal %.0f, baseline %.1f)"
                                    % (topic, label, rate, nominal, baseline["rates"][label]))
            for label, share in result["missed"].items():
                one_period = 1.0 / max(1.0, MISSED[label][1] * result["sim_s"])
                allowed = max(MISSED_SHARE, baseline["missed"][label] + MISSED_MARGIN) + one_period
                if share > allowed:
                    failures.append("%s: %s missed %.1f %% of its periods (allowed %.1f %%)"
                                    % (topic, label, 100.0 * share, 100.0 * allowed))
            sim_sleep(1.0)
        results["majors"] = len(race.majors())
        with open(os.path.join(os.environ.get("ROS_HOME", "/tmp"), "race_flood.json"), "w") as out:
            json.dump(results, out, indent=1)
        self.assertEqual(failures, [], "\n".join(failures))
        self.assertEqual(race.majors(), [], "major collision while flooded")
        for node, pid in pids.items():
            self.assertEqual(node_pid(node), pid, "%s died while flooded" % node)


if __name__ == "__main__":
    rospy.init_node(NAME[1:])
    rostest.rosrun("kmdkl_racing", "race_flood_check", Flooded)
