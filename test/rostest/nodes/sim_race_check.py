#!/usr/bin/env python3
"""rostest node: the EV completes a lap against the aggressive OV, no major collision, both MPCCs at 20 Hz;
tf map -> <car>/base_link resolves at the estimator's rate and agrees with its odometry; both robot models
and the simulator's ground-truth frames are in the tree; with ~ackermann both cars drove through
ackermann_adapter (AckermannDriveStamped) and sim_node's speed loop; KM-DKL's predictions are recalibrated
(scale per step and OOD score on the topic)."""
import math
import sys
import unittest

import rospy
import rostest
import tf2_ros
from nav_msgs.msg import Odometry
from tf2_msgs.msg import TFMessage

from kmdkl_racing.msg import Collision, TrajectoryPrediction, VehicleCommand, VehicleState

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from rostest_helpers import Collector, Diagnostics, values, wait_until  # noqa: E402

RATE, TOLERANCE = 20.0, 0.1
ESTIMATOR_RATE = 100.0  # Hz (config/nodes.yaml estimator_node.rate)
TF_CHECK_S = 6.0        # s of simulated time before the lap's end whose odometry is looked up in tf
MAX_FALLBACK_RATE = 0.05  # solver failures among the commands of the race
# Fallbacks because a solve hit the wall-time cap: the machine's load (other jobs on the 2 cores
# deschedule the solver), not the MPCC; allowed more often, and reported.
MAX_OVERRUN_RATE = 0.2
STARTUP_S, LAP_S = 300.0, 240.0  # wall-clock limits: solver/model loading, then one lap at half real time


def yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def angle_difference(a, b):
    return (a - b + math.pi) % (2.0 * math.pi) - math.pi


def stamps(collector, start=None, end=None):
    values = [m.header.stamp.to_sec() for _, m in collector.since(0.0)]
    return [t for t in values if (start is None or t >= start) and (end is None or t <= end)]


class SimulatedRace(unittest.TestCase):
    def test_one_lap_without_major_collision_with_both_mpccs_at_20_hz(self):
        ev_truth = Collector("/sim/ego/ground_truth", VehicleState)
        collisions = Collector("/sim/collisions", Collision)
        plans = {car: Collector("/%s/plan" % car, TrajectoryPrediction) for car in ("ego", "opp")}
        commands = {car: Collector("/%s/command" % car, VehicleCommand) for car in ("ego", "opp")}
        predictions = Collector("/ego/opponent/prediction", TrajectoryPrediction)
        odometry = {car: Collector("/%s/odom" % car, Odometry) for car in ("ego", "opp")}
        tf_stamps = {car: [] for car in ("ego", "opp")}
        self.buffer = tf2_ros.Buffer(rospy.Duration(30.0))

        def on_tf(message, static):  # one subscriber feeds the buffer and counts (a TransformListener would be a second)
            for transform in message.transforms:
                if static:
                    self.buffer.set_transform_static(transform, "tf_static")
                    continue
                self.buffer.set_transform(transform, "tf")
                for car in tf_stamps:
                    if transform.child_frame_id == "%s/base_link" % car:
                        tf_stamps[car].append(transform.header.stamp.to_sec())

        rospy.Subscriber("/tf", TFMessage, on_tf, callback_args=False, queue_size=500)
        rospy.Subscriber("/tf_static", TFMessage, on_tf, callback_args=True, queue_size=10)
        diagnostics = Diagnostics()
        drives = {}
        if rospy.get_param("~ackermann", False):
            from ackermann_msgs.msg import AckermannDriveStamped

            drives = {car: Collector("/%s/vesc/high_level/ackermann_cmd_mux/input/nav_0" % car, AckermannDriveStamped)
                      for car in ("ego", "opp")}
        self.assertTrue(wait_until(lambda: all(p.items for p in plans.values()), STARTUP_S),
                        "the MPCC nodes never published a plan")
        race_start = max(stamps(p)[0] for p in plans.values())
        start_lap = ev_truth.items[-1][1].lap

        def lap_done():
            return ev_truth.items[-1][1].lap > start_lap or any(m.severity == "major" for _, m in collisions.since(0.0))

        self.assertTrue(wait_until(lap_done, LAP_S), "the EV did not complete a lap")
        majors = [m for _, m in collisions.since(0.0) if m.severity == "major"]
        self.assertEqual(majors, [], "major collision(s): %s" % [(m.reasons, m.header.stamp.to_sec()) for m in majors])
        race_end = ev_truth.items[-1][1].header.stamp.to_sec()
        self.assertGreater(race_end - race_start, 5.0)
        for car, collector in plans.items():
            count = len(stamps(collector, race_start, race_end))
            rate = (count - 1) / (race_end - race_start)
            self.assertGreaterEqual(rate, RATE * (1 - TOLERANCE), "%s MPCC plans at %.1f Hz (sim time)" % (car, rate))
            self.assertLessEqual(rate, RATE * (1 + TOLERANCE), "%s MPCC plans at %.1f Hz (sim time)" % (car, rate))
        for car, collector in commands.items():
            raced = [m for _, m in collector.since(0.0) if race_start <= m.header.stamp.to_sec() <= race_end]
            solve_times = {m.header.stamp.to_sec(): m.computation_time for _, m in plans[car].since(0.0)}
            cap = rospy.get_param("~max_wall_time")
            failed = [m for m in raced if m.status != VehicleCommand.STATUS_OK]
            overruns = [m for m in failed if solve_times.get(m.header.stamp.to_sec(), 0.0) >= 0.9 * cap]
            rospy.loginfo("sim_race_check: %s MPCC: %d commands, %d fallbacks, %d of them at the %.2f s wall-time cap",
                          car, len(raced), len(failed), len(overruns), cap)
            self.assertLessEqual(len(failed) - len(overruns), MAX_FALLBACK_RATE * len(raced),
                                 "%s MPCC: %d of %d commands were fallbacks (%d at the wall-time cap)"
                                 % (car, len(failed), len(raced), len(overruns)))
            self.assertLessEqual(len(overruns), MAX_OVERRUN_RATE * len(raced),
                                 "%s MPCC: %d of %d solves hit the wall-time cap" % (car, len(overruns), len(raced)))
        used = {m.predictor for _, m in predictions.since(0.0)}
        self.assertIn("kmdkl", used, "the EV never predicted with KM-DKL: %s" % sorted(used))
        # KM-DKL's predictions are recalibrated: the scale per step and the OOD score are on the topic
        kmdkl = [m for _, m in predictions.since(0.0) if m.predictor == "kmdkl"]
        for message in kmdkl:
            self.assertEqual(message.calibration, "online")
            self.assertEqual(len(message.covariance_scale), len(message.s))
            self.assertTrue(all(v > 0.0 for v in message.covariance_scale))
            self.assertEqual(len(message.one_sigma_scale), len(message.s))
            self.assertTrue(all(0.0 < v <= 4.0 for v in message.one_sigma_scale))
            self.assertTrue(0.0 <= message.ood_score <= 1.0, message.ood_score)
        # and the scales moved during the lap: the recalibrator was fed the opponent's states
        self.assertTrue(any(list(m.covariance_scale) != list(kmdkl[0].covariance_scale) for m in kmdkl),
                        "the covariance scales never changed during the lap")
        for car, collector in drives.items():
            raced = [m for _, m in collector.since(0.0) if race_start <= m.header.stamp.to_sec() <= race_end]
            self.assertGreater(len(raced), 20.0 * (race_end - race_start), "%s: too few drive commands" % car)
            self.assertGreater(max(m.drive.speed for m in raced), 0.8, "%s was never driven fast" % car)
            adapter = [status for t, status in diagnostics.matching("ackermann_adapter")  # once both MPCCs run
                       if status.hardware_id == car and race_start + 1.0 <= t <= race_end]
            self.assertTrue(adapter, "no diagnostics from %s's ackermann_adapter" % car)
            self.assertTrue(all(status.level == status.OK for status in adapter),
                            "%s ackermann_adapter: %s" % (car, sorted({s.message for s in adapter})))
            actuation = [status for t, status in diagnostics.matching("sim %s actuation" % car) if t >= race_start]
            self.assertTrue(actuation and actuation[-1].message == "driven by ackermann",
                            "sim_node's diagnostics of %s: %s" % (car, [s.message for s in actuation[-3:]]))
            self.assertEqual(values(actuation[-1])["input"], "ackermann")
        self.check_tf(odometry, tf_stamps, race_end)

    def check_tf(self, odometry, tf_stamps, race_end):
        """Every odometry message of the last TF_CHECK_S s is found in tf at its stamp, with its pose."""
        for car in ("ego", "opp"):
            window = [m for _, m in odometry[car].since(0.0) if race_end - TF_CHECK_S <= m.header.stamp.to_sec()
                      <= race_end - 0.5]
            self.assertGreater(len(window), 0.9 * ESTIMATOR_RATE * (TF_CHECK_S - 0.5), "%s: odometry too slow" % car)
            failures, worst_position, worst_yaw = [], 0.0, 0.0
            for message in window:
                try:
                    transform = self.buffer.lookup_transform("map", "%s/base_link" % car, message.header.stamp,
                                                             rospy.Duration(0.0)).transform
                except tf2_ros.TransformException as error:
                    failures.append(str(error))
                    continue
                pose = message.pose.pose
                worst_position = max(worst_position, math.hypot(transform.translation.x - pose.position.x,
                                                                transform.translation.y - pose.position.y))
                worst_yaw = max(worst_yaw, abs(angle_difference(yaw(transform.rotation), yaw(pose.orientation))))
            self.assertEqual(failures, [], "%s: %d of %d tf lookups failed" % (car, len(failures), len(window)))
            self.assertLess(worst_position, 1e-6, "%s: tf and odometry differ by %.3g m" % (car, worst_position))
            self.assertLess(worst_yaw, 1e-6, "%s: tf and odometry differ by %.3g rad" % (car, worst_yaw))
            broadcast = [t for t in tf_stamps[car] if race_end - TF_CHECK_S <= t <= race_end - 0.5]
            rate = len(set(broadcast)) / (TF_CHECK_S - 0.5)
            rospy.loginfo("sim_race_check: %s: %d odometry messages found in tf (worst %.2g m, %.2g rad), "
                          "%s/base_link broadcast at %.1f Hz of simulated time", car, len(window), worst_position,
                          worst_yaw, car, rate)
            self.assertGreater(rate, 0.9 * ESTIMATOR_RATE, "%s/base_link broadcast at %.1f Hz" % (car, rate))
            # the robot model (robot_state_publisher, /tf_static) and the simulator's ground truth
            wheel = self.buffer.lookup_transform("%s/base_link" % car, "%s/wheel_fl" % car, rospy.Time(0),
                                                 rospy.Duration(1.0)).transform.translation
            self.assertGreater(wheel.x, 0.1)
            truth = self.buffer.lookup_transform("%s/base_link" % car, "sim/%s/base_link" % car, rospy.Time(0),
                                                 rospy.Duration(1.0)).transform.translation
            self.assertLess(math.hypot(truth.x, truth.y), 0.1, "%s: estimate and ground truth frames far apart" % car)


if __name__ == "__main__":
    rospy.init_node("sim_race_check")
    rostest.rosrun("kmdkl_racing", "sim_race_check", SimulatedRace)
