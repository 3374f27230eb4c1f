#!/usr/bin/env python3
"""rostest node: every car receives every other's state at >= 45 Hz under its car id (the ego both opponents' on
its one opponent/state); a killed estimator is reported stale in 0.5 s, and only that car's states stop."""
import sys
import unittest

import rosnode
import rospy
import rostest

from kmdkl_racing.msg import VehicleState

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from rostest_helpers import Collector, Diagnostics, values, wait_until  # noqa: E402

MIN_RATE = 45.0
STALE_WITHIN = 0.5
WINDOW = 3.0  # s of sim time over which the rate is measured


class StateExchange(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.ego_receives = Collector("/ego/opponent/state", VehicleState)
        cls.opp_receives = Collector("/opp/opponent/state", VehicleState)
        cls.opp2_receives = Collector("/opp2/opponent/state", VehicleState)
        cls.opp_state = Collector("/opp/state", VehicleState)
        cls.diagnostics = Diagnostics()

    def statuses_of(self, car):
        """(time, status) of the ego's exchange status of `car` (not of a car whose name it begins)."""
        name = "ego state of %s" % car
        return [(t, status) for t, status in self.diagnostics.matching(name) if status.name.endswith(name)]

    def test_1_each_car_receives_every_other_at_45_hz(self):
        self.assertTrue(wait_until(lambda: self.ego_receives.items and self.opp_receives.items
                                   and self.opp2_receives.items, 30.0),
                        "the cars never received each other's state")
        start = rospy.get_time()
        self.assertTrue(wait_until(lambda: rospy.get_time() >= start + WINDOW, 30.0), "the sim clock stalled")
        for name, collector, senders in (("ego", self.ego_receives, ("opp", "opp2")),
                                         ("opp", self.opp_receives, ("ego",)), ("opp2", self.opp2_receives, ("ego",))):
            received = [m for t, m in collector.since(start) if t < start + WINDOW]
            self.assertEqual(sorted({m.car_id for m in received}), sorted(senders), "%s received" % name)
            for sender in senders:
                rate = sum(m.car_id == sender for m in received) / WINDOW
                self.assertGreaterEqual(rate, MIN_RATE, "%s receives the state of %s at %.1f Hz" % (name, sender, rate))

    def test_2_a_killed_estimator_is_reported_stale_within_half_a_second(self):
        killed, failed = rosnode.kill_nodes(["/opp/estimator"])
        self.assertEqual(failed, [], "could not kill /opp/estimator")

        def stale_reported():
            last = self.opp_state.last_time()
            return last is not None and any(
                t > last and status.level >= status.ERROR and values(status).get("stale") == "True"
                for t, status in self.statuses_of("opp"))

        self.assertTrue(wait_until(stale_reported, 20.0), "ego never reported the state of opp stale")
        last = self.opp_state.last_time()
        reported = min(t for t, status in self.statuses_of("opp")
                       if t > last and values(status).get("stale") == "True")
        self.assertLessEqual(reported - last, STALE_WITHIN,
                             "stale reported %.3f s after the last state of opp" % (reported - last))
        republished_after = [m.car_id for _, m in self.ego_receives.since(reported)]
        self.assertNotIn("opp", republished_after, "ego kept republishing the stale state")
        self.assertTrue(wait_until(lambda: any(m.car_id == "opp2" for _, m in self.ego_receives.since(reported)), 5.0),
                        "the ego stopped republishing opp2 with opp")
        self.assertFalse(any(values(status).get("stale") == "True"
                             for t, status in self.statuses_of("opp2") if t > reported),
                         "opp2 was reported stale with opp")


if __name__ == "__main__":
    rospy.init_node("state_exchange_check")
    rostest.rosrun("kmdkl_racing", "state_exchange_check", StateExchange)
