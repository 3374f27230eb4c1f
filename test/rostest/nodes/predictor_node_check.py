#!/usr/bin/env python3
"""rostest node: drives predictor_node with synthetic states and plans, then silences the opponent; then
drives the second predictor_node (/multi, ~others opp,opp2) with two opponents, one beyond the radius."""
import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest

from kmdkl_racing import realtime
from kmdkl_racing.msg import TrajectoryPrediction, VehicleState
from kmdkl_racing.paths import default_track_path
from kmdkl_racing.ros.params import node_settings
from kmdkl_racing.track import Track

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from rostest_helpers import Collector, Diagnostics, values, wait_until  # noqa: E402

RATE, TOLERANCE, WINDOW = 10.0, 0.1, 5.0
SPEED = 1.4


class SyntheticCars:
    """Both cars on the track at constant speed (OV 1.2 m ahead), the EV's plan, at 50 Hz."""

    def __init__(self):
        self.track = Track.from_yaml(default_track_path())
        self.ev = rospy.Publisher("/ego/state", VehicleState, queue_size=5)
        self.ov = rospy.Publisher("/ego/opponent/state", VehicleState, queue_size=5)
        self.plan = rospy.Publisher("/ego/plan", TrajectoryPrediction, queue_size=5)
        self.opponent_silent = threading.Event()
        self.start = time.monotonic()
        threading.Thread(target=self.run, daemon=True).start()

    def state(self, car, s, e_lat, stamp):
        x, y, psi = (float(v) for v in self.track.to_cartesian(self.track.wrap(s), e_lat, 0.0))
        message = VehicleState(car_id=car, x=x, y=y, psi=psi, v_lon=SPEED, s=float(self.track.wrap(s)), e_lat=e_lat,
                               covariance=list(np.diag([1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3]).ravel()))
        message.header.stamp = stamp
        return message

    def run(self):
        rate = rospy.Rate(50)
        while not rospy.is_shutdown():
            stamp = rospy.Time.now()
            s = SPEED * (time.monotonic() - self.start)
            self.ev.publish(self.state("ego", s, -0.2, stamp))
            if not self.opponent_silent.is_set():
                self.ov.publish(self.state("opp", s + 1.2, 0.2, stamp))
            plan = TrajectoryPrediction(predictor="mpcc_ego", dt=0.1)
            plan.header.stamp = stamp
            future = s + SPEED * 0.1 * np.arange(1, 13)
            x, y, psi = self.track.to_cartesian(self.track.wrap(future), -0.2, 0.0)
            plan.s, plan.e_lat = list(self.track.wrap(future)), [-0.2] * 12
            plan.e_psi, plan.v_lon = [0.0] * 12, [SPEED] * 12
            plan.x, plan.y, plan.psi = list(x), list(y), list(psi)
            plan.xy_covariance, plan.s_variance, plan.e_lat_variance = [0.0] * 48, [0.0] * 12, [0.0] * 12
            self.plan.publish(plan)
            rate.sleep()


class TwoOpponents(SyntheticCars):
    """For /multi/predictor (SyntheticCars' states, no plan): the EV, opp 1.2 m ahead and opp2
    `opp2_gap` m ahead (beyond the prediction radius until moved), both on the one opponent/state under
    their car ids; a few states of a car it does not predict."""

    def __init__(self):
        self.track = Track.from_yaml(default_track_path())
        self.ev = rospy.Publisher("/multi/state", VehicleState, queue_size=5)
        self.ov = rospy.Publisher("/multi/opponent/state", VehicleState, queue_size=20)
        self.opp2_gap = node_settings("predictor_node", lambda name, default: default).prediction_radius + 2.0
        self.start = time.monotonic()
        threading.Thread(target=self.run, daemon=True).start()

    def run(self):
        rate = rospy.Rate(50)
        sent = 0
        while not rospy.is_shutdown():
            stamp = rospy.Time.now()
            s = SPEED * (time.monotonic() - self.start)
            try:
                self.ev.publish(self.state("ego", s, -0.2, stamp))
                self.ov.publish(self.state("opp", s + 1.2, 0.2, stamp))
                self.ov.publish(self.state("opp2", s + self.opp2_gap, 0.0, stamp))
                if sent < 5:
                    self.ov.publish(self.state("stranger", s + 3.0, 0.0, stamp))
                    sent += 1
            except rospy.ROSException:  # the test is over: its topics are closed
                return
            rate.sleep()


class PredictorNode(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.predictions = Collector("/ego/opponent/prediction", TrajectoryPrediction)
        cls.diagnostics = Diagnostics()
        cls.cars = SyntheticCars()

    def test_1_kmdkl_at_10_hz_with_12_steps_and_psd_covariances(self):
        self.assertTrue(wait_until(lambda: any(m.predictor == "kmdkl" for _, m in self.predictions.since(0.0)), 60.0),
                        "no KM-DKL prediction (model not loaded?): %s"
                        % sorted({m.predictor for _, m in self.predictions.since(0.0)}))
        start = rospy.get_time()
        wait_until(lambda: rospy.get_time() >= start + WINDOW, WINDOW + 5.0)
        window = [m for t, m in self.predictions.since(start) if t < start + WINDOW]
        rate = len(window) / WINDOW
        self.assertGreaterEqual(rate, RATE * (1 - TOLERANCE), "predictions at %.2f Hz" % rate)
        self.assertLessEqual(rate, RATE * (1 + TOLERANCE), "predictions at %.2f Hz" % rate)
        for message in window:
            self.assertEqual(message.predictor, "kmdkl")
            self.assertEqual(len(message.s), 12)
            self.assertEqual(len(message.xy_covariance), 48)
            for block in np.array(message.xy_covariance).reshape(12, 2, 2):
                self.assertTrue(np.allclose(block, block.T))
                self.assertGreaterEqual(np.linalg.eigvalsh(block).min(), -1e-12)
            self.assertTrue(all(v >= 0 for v in message.s_variance) and all(v >= 0 for v in message.e_lat_variance))
            ahead = self.cars.track.gap(message.s[-1], message.s[0])
            self.assertGreater(ahead, 0.5, "the OV is predicted to move forwards")
            # recalibrated (config/predictor.yaml's default): a positive scale per step and an OOD score
            self.assertEqual(message.calibration, "online")
            self.assertEqual(len(message.covariance_scale), 12)
            self.assertTrue(all(v > 0.0 for v in message.covariance_scale))
            self.assertEqual(len(message.one_sigma_scale), 12)
            self.assertTrue(all(0.0 < v <= 4.0 for v in message.one_sigma_scale))
            self.assertTrue(0.0 <= message.ood_score <= 1.0, message.ood_score)
        # the recalibrator scores the matured steps against the opponent states the node receives
        matured = [s for _, s in self.diagnostics.matching("prediction")
                   if any(v.key == "matured predictions (last step)" and int(v.value) > 0 for v in s.values)]
        self.assertTrue(matured, "the diagnostics show no matured prediction")
        keys = {v.key for v in matured[-1].values}
        for key in ("calibration", "covariance scale per step", "coverage 2-sigma per step (nominal 0.86)", "ood score",
                    "out of distribution", "scheduling"):
            self.assertIn(key, keys)
        # config/nodes.yaml's realtime_priority where this machine grants SCHED_FIFO, else normal and why
        scheduling = next(v.value for v in matured[-1].values if v.key == "scheduling")
        if realtime.refusal(10) is None:
            self.assertEqual(scheduling, "SCHED_FIFO priority 10")
        else:
            self.assertTrue(scheduling.startswith(realtime.NORMAL + ": SCHED_FIFO priority 10 refused"), scheduling)

    def test_2_falls_back_to_cav_when_the_opponent_stops_then_goes_silent(self):
        self.cars.opponent_silent.set()
        silenced = rospy.get_time()
        self.assertTrue(wait_until(lambda: any(m.predictor == "kmdkl->cav" for _, m in self.predictions.since(silenced)),
                                   5.0), "never fell back to CAV after the opponent state stopped")
        first = min(t for t, m in self.predictions.since(silenced) if m.predictor == "kmdkl->cav")
        self.assertLessEqual(first - silenced, 0.3 + 0.2, "fell back %.2f s after the opponent stopped" % (first - silenced))
        self.assertTrue(wait_until(lambda: any("CAV fallback" in s.message for t, s in
                                               self.diagnostics.matching("prediction") if t >= silenced), 5.0),
                        "the diagnostics do not report the fallback")
        time.sleep(2.0)
        late = [t for t, _ in self.predictions.since(silenced + 1.3)]
        self.assertEqual(late, [], "still predicting from an opponent state lost for over a second")
        self.assertTrue(any("lost" in s.message for t, s in self.diagnostics.matching("prediction") if t >= silenced))

    def test_3_two_opponents_each_under_its_car_id_only_within_the_radius(self):
        predictions = Collector("/multi/opponent/prediction", TrajectoryPrediction)
        cars = TwoOpponents()
        self.assertTrue(wait_until(lambda: any(m.predictor == "kmdkl" for _, m in predictions.since(0.0)), 10.0),
                        "no KM-DKL prediction of two opponents: %s"
                        % sorted({(m.car_id, m.predictor) for _, m in predictions.since(0.0)}))
        start = rospy.get_time()
        time.sleep(1.0)
        window = predictions.since(start)
        self.assertGreaterEqual(len(window), 8, "%d predictions in 1 s" % len(window))
        self.assertEqual({m.car_id for _, m in window}, {"opp"}, "opp2 is beyond the radius: not predicted")
        out = [s for t, s in self.diagnostics.matching("multi/predictor: prediction of opp2") if t >= start]
        self.assertTrue(out and "prediction radius" in out[-1].message, out[-1].message if out else "no status")
        self.assertEqual(values(out[-1])["in prediction range"], "no")
        network = [s for t, s in self.diagnostics.matching("multi/predictor: network")
                   if t >= start and s.name == "multi/predictor: network"]  # not "network of opp2's plan"
        self.assertTrue(network and "stranger" in network[-1].message, network[-1].message if network else "none")
        cars.opp2_gap = -2.0  # behind the EV, within the radius: its history is full already
        moved = rospy.get_time()
        self.assertTrue(wait_until(lambda: any(m.car_id == "opp2" and m.predictor == "kmdkl"
                                               for _, m in predictions.since(moved)), 3.0),
                        "no KM-DKL prediction of opp2 once within the radius")
        latest = {m.car_id: m for _, m in predictions.since(moved)}
        self.assertEqual(set(latest), {"opp", "opp2"})
        gap = self.cars.track.gap(latest["opp"].s[0], latest["opp2"].s[0])
        self.assertAlmostEqual(gap, 3.2, delta=0.6, msg="each prediction starts from its own car")


if __name__ == "__main__":
    rospy.init_node("predictor_node_check")
    rostest.rosrun("kmdkl_racing", "predictor_node_check", PredictorNode)
