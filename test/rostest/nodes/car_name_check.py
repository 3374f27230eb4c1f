#!/usr/bin/env python3
"""rostest node of car_name.test: a car named red, configured by config/cars/ego, runs the ego stack."""
import math
import sys
import unittest

import rospy
import rostest
import tf2_ros
from nav_msgs.msg import Odometry, Path

from kmdkl_racing.msg import LapTime, VehicleState

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from rostest_helpers import Collector, Diagnostics, wait_until  # noqa: E402

STARTUP_S, LAP_S = 200.0, 200.0  # wall-clock limits: solver loading, then the out-lap and one lap at half speed


class AnyCarName(unittest.TestCase):
    def test_a_car_named_red(self):
        truth = Collector("/sim/red/ground_truth", VehicleState)
        estimate = Collector("/red/state", VehicleState)
        odometry = Collector("/red/odom", Odometry)
        paths = Collector("/red/plan_path", Path)
        laps = Collector("/red/laps", LapTime)
        diagnostics = Diagnostics()
        buffer = tf2_ros.Buffer()
        tf2_ros.TransformListener(buffer)
        self.assertTrue(wait_until(lambda: paths.items, STARTUP_S), "red's MPCC never planned")

        # the car's settings on the parameter server: its nodes.yaml, and the launch argument that overrides
        self.assertEqual(rospy.get_param("/red/mpcc/rate"), 20.0)
        self.assertEqual(rospy.get_param("/red/mpcc/diagnostic_period"), 0.1)
        self.assertEqual(rospy.get_param("/red/mpcc/max_wall_time"), 0.09)
        self.assertEqual(rospy.get_param("/red/state_exchange/stale_after"), 0.25)
        self.assertTrue(rospy.get_param("/red/estimator/publish_tf"))
        self.assertTrue(rospy.get_param("/red/mpcc/config").endswith("config/cars/ego/mpcc.yaml"))
        self.assertIn('<link name="red/base_link"/>', rospy.get_param("/red/robot_description"))

        path = paths.items[-1][1]
        self.assertEqual((path.header.frame_id, len(path.poses)), ("map", 12))
        transform = buffer.lookup_transform("map", "red/base_link", rospy.Time(0), rospy.Duration(5.0)).transform
        odom = odometry.items[-1][1].pose.pose.position
        self.assertLess(math.hypot(transform.translation.x - odom.x, transform.translation.y - odom.y), 0.1)
        buffer.lookup_transform("red/base_link", "red/wheel_rr", rospy.Time(0), rospy.Duration(5.0))
        buffer.lookup_transform("red/base_link", "sim/red/base_link", rospy.Time(0), rospy.Duration(5.0))

        self.assertTrue(wait_until(lambda: laps.items, LAP_S), "no lap timed; lap counts seen: %s"
                        % sorted({m.lap for _, m in truth.since(0.0)}))
        record = laps.items[0][1]
        # the lap is timed from the estimate, which can reach this node before the simulator's ground
        # truth of the same moment does (a loaded machine: the second crossing was then missing): wait
        # for the truth to pass the lap's stamp
        passed = record.header.stamp.to_sec() + 0.5
        wait_until(lambda: truth.since(passed), 30.0)
        crossings = []
        previous = None
        for _, message in truth.since(0.0):  # the simulator counts laps from the start: find the lap line by s
            if previous is not None and message.s < previous.s - 9.0:
                crossings.append(message.header.stamp.to_sec())
            previous = message
        changes = []
        for _, message in estimate.since(0.0):
            if not changes or changes[-1][1] != message.lap:
                changes.append((round(message.header.stamp.to_sec(), 3), message.lap, round(message.s, 3)))
        self.assertGreaterEqual(len(crossings), 2, "the ground truth crossed the line at %s; the estimate's laps: %s; "
                                "the lap: %s" % (crossings, changes, record))
        true_lap = crossings[1] - crossings[0]
        rospy.loginfo("car_name_check: red lap %d timed %.3f s from its estimate, %.3f s by the ground truth, "
                      "mean |e_lat| %.3f m", record.lap, record.lap_time, true_lap, record.mean_abs_e_lat)
        self.assertEqual((record.car_id, record.lap, record.laps_timed), ("red", 1, 1))
        self.assertLess(abs(record.lap_time - true_lap), 0.05)
        self.assertEqual(record.best_lap_time, record.lap_time)
        self.assertLess(record.mean_abs_e_lat, 0.85)
        self.assertTrue(diagnostics.matching("red lap_timer"), "no lap_timer diagnostics")


if __name__ == "__main__":
    rospy.init_node("car_name_check")
    rostest.rosrun("kmdkl_racing", "car_name_check", AnyCarName)
