#!/usr/bin/env python3
"""rostest node: spoofed publishers during a simulated race (docs/network-safety.md).

After 3 s of racing this node (not on any allow-list) publishes a valid-looking opponent, a car on
the track's centre line half a lap from the true OV, moving at race speed, stamped now, on
/ego/opponent/state (the ego predictor's and MPCC's input) and on /opp/state (the OV's own state:
the EV's state exchange's input and the OV's MPCC's) at 50 Hz for SPOOF_S s of sim time; then
`rosbag play` replays a bag of such states on /ego/opponent/state. Checked:
- the ego's predictor, MPCC and state exchange and the OV's MPCC report ERROR naming this node in their
  `network` diagnostics within 1 s of sim time, and name the bag's node as `rosbag play`;
- nothing spoofed reached them: every prediction the ego publishes starts at the true OV, not at the
  spoofed car, and every state the ego's state exchange republishes is the true OV's;
- no major collision, no node died, the EV raced on.
The figures go to $ROS_HOME/race_spoof.json and to the output (SPOOF lines).
"""
import bisect
import json
import math
import os
import subprocess
import sys
import threading
import time
import unittest

import numpy as np
import rosbag
import rospy
import rostest

from kmdkl_racing.msg import TrajectoryPrediction, VehicleState
from kmdkl_racing.paths import default_track_path
from kmdkl_racing.track import Track

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from fault_tools import DiagnosticsLog, RaceWatch, node_pid, sim_sleep  # noqa: E402
from rostest_helpers import Collector, wait_until  # noqa: E402

NAME = "/race_spoof_check"
SPOOF_S = 6.0            # s of sim time of spoofing by this node
RATE = 50.0              # Hz of the spoofed states (wall)
BAG_S = 6.0              # s of states in the replayed bag
WITHIN = 1.0             # s of sim time from the first spoofed state to the ERROR naming it
NEAR_TRUTH = 0.75        # m: a prediction's first step (0.1 s ahead), or a republished state, this close to the true OV
MIN_SPOOF_DISTANCE = 2.0 * NEAR_TRUTH  # m: the spoofed car this far from the true OV: the two cannot be mistaken
NODES = ["/sim", "/ego/estimator", "/ego/state_exchange", "/ego/predictor", "/ego/mpcc", "/opp/estimator",
         "/opp/state_exchange", "/opp/mpcc"]
NETWORK = {"ego predictor": ("ego/predictor: network", "/ego/opponent/state"),
           "ego mpcc": ("ego/mpcc: network", "/ego/opponent/state"),
           "ego state_exchange": ("ego/state_exchange: network", "/opp/state"),
           "opp mpcc": ("opp/mpcc: network", "/opp/state")}


class Truth:
    """Each car's ground truth, (stamp, x, y), to look up where a car was at a time."""

    def __init__(self):
        self.lock = threading.Lock()
        self.items = {car: ([], []) for car in ("ego", "opp")}
        for car in self.items:
            rospy.Subscriber("/sim/%s/ground_truth" % car, VehicleState, self._on, callback_args=car, queue_size=100)

    def _on(self, message, car):
        with self.lock:
            stamps, points = self.items[car]
            stamps.append(message.header.stamp.to_sec())
            points.append((message.x, message.y, message.s, message.lap))

    def at(self, car, stamp):
        with self.lock:
            stamps, points = self.items[car]
            if not stamps:
                return None
            i = min(max(bisect.bisect_left(stamps, stamp), 0), len(stamps) - 1)
            if abs(stamps[i] - stamp) > 0.05:
                return None
            return points[i]

    def latest(self, car):
        with self.lock:
            return self.items[car][1][-1] if self.items[car][1] else None


class Republished:
    """The states on /ego/opponent/state with the node that published each (its connection header)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.items = []
        rospy.Subscriber("/ego/opponent/state", VehicleState, self._on, queue_size=200)

    def _on(self, message):
        caller = (getattr(message, "_connection_header", None) or {}).get("callerid", "")
        with self.lock:
            self.items.append((caller, message.header.stamp.to_sec(), message.x, message.y))


class Spoofer:
    """A car that is not there: on the centre line half a lap from the true OV (the track's legs lie
    2 m apart, so at least ~1.8 m from it, and from the EV close to it), at race speed, stamped now."""

    def __init__(self, track, truth):
        self.track, self.truth = track, truth
        self.sent = ([], [])  # stamps, (x, y): where the spoofed car was said to be

    def message(self, stamp, car_id="opp"):
        opp = self.truth.latest("opp")
        s = opp[2] + 0.5 * self.track.length
        x, y, psi = self.track.centreline(s)
        message = VehicleState()
        message.header.stamp = rospy.Time.from_sec(stamp)
        message.header.frame_id = "map"
        message.car_id = car_id
        message.x, message.y, message.psi = float(x), float(y), float(psi)
        message.v_lon, message.s, message.lap = 2.0, float(self.track.wrap(s)), int(opp[3])
        message.covariance = list(np.diag([1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3]).ravel())
        self.sent[0].append(stamp)
        self.sent[1].append((message.x, message.y))
        return message

    def position(self, stamp):
        """Where the spoofed car was said to be at `stamp` (the nearest message sent), None before the first."""
        stamps, points = self.sent
        if not stamps or stamp < stamps[0] - 0.05:
            return None
        i = min(bisect.bisect_left(stamps, stamp), len(stamps) - 1)
        return points[i]


class SpoofedRace(unittest.TestCase):
    def test_spoofed_publishers_never_reach_the_control_loops(self):
        track = Track.from_yaml(str(default_track_path()))
        diagnostics = DiagnosticsLog()
        race = RaceWatch(track.length)
        truth = Truth()
        republished = Republished()
        predictions = Collector("/ego/opponent/prediction", TrajectoryPrediction)
        plans = {car: Collector("/%s/plan" % car, TrajectoryPrediction) for car in ("ego", "opp")}
        spoof = {topic: rospy.Publisher(topic, VehicleState, queue_size=10)
                 for topic in ("/ego/opponent/state", "/opp/state")}
        self.assertTrue(wait_until(lambda: all(p.items for p in plans.values()), 300.0), "no plans: the race did not start")
        self.assertTrue(wait_until(lambda: predictions.items, 120.0), "no predictions: the predictor did not start")
        # the spoofer's connections to every node it attacks
        targets = {"/ego/opponent/state": ("/ego/predictor", "/ego/mpcc"), "/opp/state": ("/ego/state_exchange", "/opp/mpcc")}
        self.assertTrue(wait_until(lambda: all(spoof[topic].impl.has_connection(node) for topic, nodes in targets.items()
                                               for node in nodes), 30.0), "the spoofer is not connected to %s" % targets)
        pids = {node: node_pid(node) for node in NODES}
        sim_sleep(3.0)
        spoofer = Spoofer(track, truth)
        mark, start = diagnostics.mark(), rospy.get_time()
        sent = 0
        while rospy.get_time() - start < SPOOF_S and not rospy.is_shutdown():
            now = rospy.get_time()
            for topic, publisher in spoof.items():
                publisher.publish(spoofer.message(now))
            sent += 1
            time.sleep(1.0 / RATE)
        spoof_end = rospy.get_time()
        figures = {"spoofed_states_per_topic": sent, "spoof_sim_s": spoof_end - start}
        wait_until(lambda: all(diagnostics.first(mark, name, "ERROR", [NAME]) for name, _ in NETWORK.values()), 10.0)
        failures = []
        for label, (name, topic) in NETWORK.items():
            item = diagnostics.first(mark, name, "ERROR", [NAME])
            figures["%s ERROR after (s)" % label] = None if item is None else round(item[0] - start, 3)
            if item is None:
                failures.append("%s: no ERROR naming %s" % (name, NAME))
                continue
            if item[0] - start > WITHIN:
                failures.append("%s: ERROR naming %s after %.2f s (> %.1f s)" % (name, NAME, item[0] - start, WITHIN))
            latest = diagnostics.latest(name)
            dropped = int(latest[4].get("intruder %s on %s" % (NAME, topic), "0"))
            figures["%s dropped" % label] = dropped
            if dropped < 0.5 * sent:  # rospy's queue of 1 may drop some before the check sees them
                failures.append("%s counted %d of the %d spoofed states on %s" % (name, dropped, sent, topic))
            print("SPOOF %s: %s" % (name, item[3][:200]), flush=True)

        # rosbag play of such states on the live master: named as a replayed bag
        bag_path = os.path.join(os.environ.get("ROS_HOME", "/tmp"), "spoof.bag")
        now = rospy.get_time()
        with rosbag.Bag(bag_path, "w") as bag:
            for i in range(int(BAG_S * RATE)):
                stamp = now + 2.0 + i / RATE
                bag.write("/ego/opponent/state", spoofer.message(stamp), rospy.Time.from_sec(stamp))
        mark_bag = diagnostics.mark()
        play = subprocess.run(["rosbag", "play", "-q", "-d", "1", bag_path], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, timeout=120)
        self.assertEqual(play.returncode, 0, play.stdout.decode(errors="replace")[-2000:])
        for name in ("ego/predictor: network", "ego/mpcc: network"):
            item = diagnostics.first(mark_bag, name, "ERROR", ["rosbag play"])
            figures["%s names the bag" % name] = item is not None
            if item is None or "/play_" not in item[3]:
                failures.append("%s did not name rosbag play's node" % name)
            else:
                print("SPOOF bag %s: %s" % (name, item[3][:200]), flush=True)
        sim_sleep(1.0)
        end = rospy.get_time()

        # nothing spoofed reached the predictor: its predictions start at the true OV
        checked = far = 0
        for _, prediction in predictions.since(start):
            stamp = prediction.header.stamp.to_sec() + prediction.dt
            true = truth.at("opp", stamp)
            spoofed = spoofer.position(stamp)
            if true is None or not prediction.x:
                continue
            checked += 1
            error = math.hypot(prediction.x[0] - true[0], prediction.y[0] - true[1])
            if error > NEAR_TRUTH:
                far += 1
                failures.append("a prediction at %.2f starts %.2f m from the true OV (%.2f m from the spoofed car)"
                                % (stamp, error, math.hypot(prediction.x[0] - spoofed[0], prediction.y[0] - spoofed[1])
                                   if spoofed else float("nan")))
        figures["predictions checked"], figures["predictions off the true OV"] = checked, far
        self.assertGreater(checked, 10, "too few predictions during the spoofing")
        # ... nor the EV's state exchange: what it republishes is the true OV
        with republished.lock:
            ours = [item for item in republished.items if item[0] == "/ego/state_exchange" and item[1] >= start]
        leaked = 0
        for _, stamp, x, y in ours:
            true = truth.at("opp", stamp)
            if true is not None and math.hypot(x - true[0], y - true[1]) > NEAR_TRUTH:
                leaked += 1
        figures["republished states checked"], figures["republished off the true OV"] = len(ours), leaked
        if leaked:
            failures.append("the EV's state exchange republished %d states off the true OV" % leaked)
        distances = [math.hypot(p[0] - q[0], p[1] - q[1]) for p, q in
                     ((spoofer.position(t), truth.at("opp", t)) for t in np.arange(start, spoof_end, 0.5))
                     if p is not None and q is not None]
        figures["spoofed car from the true OV, min (m)"] = round(min(distances), 2) if distances else None
        figures["majors"] = len(race.majors())
        figures["ev progress (m)"] = round(race.at("ego"), 2)
        figures["sim_s"] = round(end - start, 2)
        print("SPOOF figures %s" % json.dumps(figures), flush=True)
        with open(os.path.join(os.environ.get("ROS_HOME", "/tmp"), "race_spoof.json"), "w") as out:
            json.dump(figures, out, indent=1)
        self.assertTrue(distances and min(distances) > MIN_SPOOF_DISTANCE,
                        "the spoofed car came too close to the true OV to tell them apart: %s" % distances)
        self.assertEqual(failures, [], "\n".join(failures))
        self.assertEqual(race.majors(), [], "major collision while spoofed")
        for node, pid in pids.items():
            self.assertEqual(node_pid(node), pid, "%s died while spoofed" % node)
        self.assertGreater(race.at("ego"), 5.0, "the EV did not race")


if __name__ == "__main__":
    rospy.init_node(NAME[1:])
    rostest.rosrun("kmdkl_racing", "race_spoof_check", SpoofedRace)
