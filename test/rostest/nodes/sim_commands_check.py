#!/usr/bin/env python3
"""rostest node: sim_node holds a car without commands, drives it by /<car>/command, and holds it again.

Also checks the sensor topics come at their rates (pose 40 Hz, IMU 100 Hz, wheel 50 Hz) in
simulated time and that /clock drives rospy time.
"""
import sys
import unittest

import rospy
import rostest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

from kmdkl_racing.msg import VehicleCommand, VehicleState

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from rostest_helpers import Collector, wait_until  # noqa: E402


class SimCommands(unittest.TestCase):
    def test_hold_drive_hold(self):
        truth = Collector("/sim/ego/ground_truth", VehicleState)
        poses = Collector("/ego/tracked_pose", PoseStamped)
        imu = Collector("/ego/imu", Imu)
        wheel = Collector("/ego/wheel_odom", Odometry)
        publisher = rospy.Publisher("/ego/command", VehicleCommand, queue_size=5)
        sensors = (truth, poses, imu, wheel)
        # The rate count starts once every subscription is connected: a connection still being
        # set up when counting starts (the CI machine is loaded) would look like a slow sensor.
        self.assertTrue(wait_until(lambda: all(c.items for c in sensors), 30.0), "a sensor topic never came")
        start = rospy.get_time()
        self.assertTrue(wait_until(lambda: rospy.get_time() > start + 2.0, 30.0))
        held = [m for _, m in truth.since(start)]
        self.assertLess(max(abs(m.v_lon) for m in held), 0.01, "a car without commands must stand still")
        for name, collector, rate in (("pose", poses, 40.0), ("imu", imu, 100.0), ("wheel", wheel, 50.0)):
            count = len([m for t, m in collector.since(start) if t < start + 2.0])
            self.assertAlmostEqual(count / 2.0, rate, delta=0.1 * rate, msg="%s at %.1f Hz" % (name, count / 2.0))

        drive_start = rospy.get_time()
        while rospy.get_time() < drive_start + 2.0 and not rospy.is_shutdown():
            command = VehicleCommand(force=1.0, steering=0.1, speed=1.0, status=VehicleCommand.STATUS_OK)
            command.header.stamp = rospy.Time.now()
            publisher.publish(command)
            rospy.sleep(0.05)
        moving = [m for _, m in truth.since(drive_start + 1.5)]
        self.assertGreater(moving[-1].v_lon, 0.4, "the command did not drive the car")
        self.assertGreater(moving[-1].w_z, 0.0, "positive steering turns left")

        stop = rospy.get_time()
        self.assertTrue(wait_until(lambda: rospy.get_time() > stop + 2.5, 30.0))
        stopped = [m for _, m in truth.since(stop + 2.0)]
        self.assertLess(abs(stopped[-1].v_lon), 0.05, "a car whose commands stopped must be held")


if __name__ == "__main__":
    rospy.init_node("sim_commands_check")
    rostest.rosrun("kmdkl_racing", "sim_commands_check", SimCommands)
