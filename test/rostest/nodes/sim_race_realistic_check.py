#!/usr/bin/env python3
"""rostest node: in the realistic profile the simulator runs the plant and the OV the driver that a
headless race of the same seed draws (their diagnostics), the cars race on it without a major
collision, each car receives the other's state over the emulated Wi-Fi (its latency, its
drops), the OV knows the EV only by that state, and what each car drives on is its estimate: off
the ground truth by the estimator's error (millimetres to centimetres), not zero."""
import sys
import unittest

import numpy as np
import rospy
import rostest

from kmdkl_racing.session.profiles import drawn_driver, drawn_plant, load_profile
from kmdkl_racing.control.policies import load_policy
from kmdkl_racing.msg import Collision, TrajectoryPrediction, VehicleState
from kmdkl_racing.paths import config_path, default_track_path
from kmdkl_racing.track import Track
from kmdkl_racing.vehicle import VehicleParams

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from rostest_helpers import Collector, Diagnostics, values, wait_until  # noqa: E402

STARTUP_S = 200.0   # wall s: model loading, solvers built or loaded
RACE_S = 12.0       # s of simulated racing after both MPCCs plan
MIN_PROGRESS_M = 8.0  # the EV's centre-line progress over RACE_S (about 1.5 m/s and more)


class RealisticRace(unittest.TestCase):
    def test_the_race_runs_on_the_drawn_plant_and_driver_with_estimated_states(self):
        seed = int(rospy.get_param("~seed"))
        profile = load_profile("realistic", config_path("sim.yaml"))
        plant, _ = drawn_plant(profile, VehicleParams.from_yaml(), seed)
        _, driver = drawn_driver(profile, load_policy(rospy.get_param("~policy")), seed)
        truth = {car: Collector("/sim/%s/ground_truth" % car, VehicleState) for car in ("ego", "opp")}
        states = {car: Collector("/%s/state" % car, VehicleState) for car in ("ego", "opp")}
        collisions = Collector("/sim/collisions", Collision)
        plans = {car: Collector("/%s/plan" % car, TrajectoryPrediction) for car in ("ego", "opp")}
        predictions = Collector("/ego/opponent/prediction", TrajectoryPrediction)
        diagnostics = Diagnostics()
        # the race starts with the EV's whole stack: both MPCCs planning and the predictor, which
        # loads its model last (until then the EV's MPCC holds back near the OV, as on the car)
        self.assertTrue(wait_until(lambda: all(p.items for p in plans.values()) and predictions.items, STARTUP_S),
                        "the MPCC nodes never published a plan, or the predictor no prediction")
        start = rospy.get_time()
        begin = truth["ego"].items[-1][1]
        self.assertTrue(wait_until(lambda: rospy.get_time() >= start + RACE_S, RACE_S * 6.0),
                        "simulated time did not advance %.0f s" % RACE_S)
        majors = [m for _, m in collisions.since(0.0) if m.severity == "major"]
        self.assertEqual(majors, [], "major collision(s): %s" % [(m.reasons, m.header.stamp.to_sec()) for m in majors])
        end = truth["ego"].items[-1][1]
        progress = (end.lap - begin.lap) * Track.from_yaml(default_track_path()).length + end.s - begin.s
        ego_mpcc = [status for _, status in diagnostics.matching("mpcc") if status.hardware_id == "ego"]
        rospy.loginfo("sim_race_realistic_check: the EV made %.1f m of progress in %.0f s; its MPCC says %s", progress,
                      RACE_S, sorted({status.message for status in ego_mpcc}))
        self.assertGreater(progress, MIN_PROGRESS_M, "the EV made %.1f m of progress in %.0f s (its MPCC: %s)"
                           % (progress, RACE_S, sorted({status.message for status in ego_mpcc})))

        clock = [status for _, status in diagnostics.matching("sim clock")]
        self.assertTrue(clock, "no diagnostics from sim_node")
        shown = values(clock[-1])
        self.assertEqual(shown["profile"], "realistic")
        self.assertEqual(shown["plant friction"], "%.3f" % plant.params.friction)
        self.assertEqual(shown["motor gain"], "%.3f" % plant.motor_gain)
        # the OV's MPCC task's statuses, in time order (its node's other tasks, e.g. network, match "mpcc" too)
        opponent = [status for _, status in sorted(diagnostics.matching("mpcc"), key=lambda item: item[0])
                    if status.hardware_id == "opp" and "driver" in values(status)]
        self.assertTrue(opponent, "no diagnostics from the OV's MPCC")
        expected = ", ".join("%s %.3g" % item for item in sorted(driver.items()))
        self.assertEqual(values(opponent[-1])["driver"], expected)
        self.assertTrue(values(opponent[-1])["knows the EV by"].startswith("its exchanged state"),
                        values(opponent[-1])["knows the EV by"])

        low, high = profile.exchange.latency
        for car, other in (("ego", "opp"), ("opp", "ego")):
            exchange = [status for _, status in diagnostics.matching("%s state of %s" % (car, other))]
            self.assertTrue(exchange, "no diagnostics from %s's state exchange" % car)
            shown = values(exchange[-1])
            latency, sent, dropped = (float(shown["latency mean (s)"]), int(shown["emulated link sent"]),
                                      int(shown["emulated link dropped"]))
            rospy.loginfo("sim_race_realistic_check: %s receives %s's state %.1f ms late on average, %d of %d dropped",
                          car, other, 1e3 * latency, dropped, sent)
            # the drawn latency (uniform in [low, high]) plus the estimator's and ROS's share (a few ms)
            self.assertTrue(low <= latency <= high + 0.01, "%s: mean latency %.4f s, not the link's" % (car, latency))
            self.assertGreater(sent, 500, "%s: the emulated link carried %d states" % (car, sent))
            self.assertGreater(dropped, 0, "%s: the link dropped none of %d states (drop rate %.2f)"
                               % (car, sent, profile.exchange.drop_rate))

        for car in ("ego", "opp"):
            true = [m for _, m in truth[car].since(start)]
            times = np.array([m.header.stamp.to_sec() for m in true])
            estimates = [m for _, m in states[car].since(start) if times[0] <= m.header.stamp.to_sec() <= times[-1]]
            self.assertGreater(len(estimates), 100, "%s: too few state estimates during the race" % car)
            stamps = np.array([m.header.stamp.to_sec() for m in estimates])
            errors = np.hypot([m.x for m in estimates] - np.interp(stamps, times, [m.x for m in true]),
                              [m.y for m in estimates] - np.interp(stamps, times, [m.y for m in true]))
            rmse = float(np.sqrt(np.mean(np.square(errors))))
            rospy.loginfo("sim_race_realistic_check: %s drives on its estimate, %.1f mm off the truth (RMSE, %d states)",
                          car, 1e3 * rmse, len(estimates))
            self.assertGreater(rmse, 1e-4, "%s: its state is the ground truth, not an estimate" % car)
            self.assertLess(rmse, 0.05, "%s: its estimate is %.3f m off the truth" % (car, rmse))


if __name__ == "__main__":
    rospy.init_node("sim_race_realistic_check")
    rostest.rosrun("kmdkl_racing", "sim_race_realistic_check", RealisticRace)
