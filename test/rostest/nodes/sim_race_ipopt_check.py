#!/usr/bin/env python3
"""rostest node: with backend:=ipopt both MPCC nodes solve with Ipopt (their diagnostics say so and
count its converged solves), the EV completes a lap without a major collision, and the OV, started
aggressive, drives cooperative after its switch (switch:=cooperative@10: its diagnostics' policy)."""
import sys
import unittest

import rospy
import rostest

from kmdkl_racing.msg import Collision, VehicleState
from kmdkl_racing.ros.diagnostics import loop_counts

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from rostest_helpers import Collector, Diagnostics, wait_until  # noqa: E402

STARTUP_S, LAP_S = 240.0, 120.0  # wall-clock limits: compiling Ipopt's solvers, then one lap at half real time
MAX_FALLBACK_SHARE = 0.05


class IpoptRace(unittest.TestCase):
    def test_one_lap_on_ipopt(self):
        ev_truth = Collector("/sim/ego/ground_truth", VehicleState)
        collisions = Collector("/sim/collisions", Collision)
        diagnostics = Diagnostics()

        def counts(car):
            statuses = [status for _, status in diagnostics.matching("mpcc") if status.hardware_id == car]
            found = [loop_counts((v.key, v.value) for v in status.values) for status in statuses]
            return next((c for c in reversed(found) if c is not None), None)

        def policies():
            """The OV's policy in each of its MPCC statuses, in time order (its other tasks have none)."""
            found = [(t, next((v.value for v in status.values if v.key == "policy"), None))
                     for t, status in diagnostics.matching("mpcc") if status.hardware_id == "opp"]
            return [policy for _, policy in sorted(found, key=lambda item: item[0]) if policy is not None]

        self.assertTrue(wait_until(lambda: all(counts(car) and counts(car)["solver"]["solves"] > 20
                                               for car in ("ego", "opp")), STARTUP_S),
                        "the MPCC nodes did not start solving")
        self.assertEqual(policies()[0], "aggressive")
        start_lap = ev_truth.items[-1][1].lap

        def lap_done():
            return ev_truth.items[-1][1].lap > start_lap or any(m.severity == "major" for _, m in collisions.since(0.0))

        self.assertTrue(wait_until(lap_done, LAP_S), "the EV did not complete a lap")
        majors = [m.reasons for _, m in collisions.since(0.0) if m.severity == "major"]
        self.assertEqual(majors, [], "major collision(s): %s" % majors)
        rospy.sleep(1.5)  # one more diagnostics period
        self.assertTrue(wait_until(lambda: policies()[-1] == "cooperative", 25.0),
                        "the OV did not switch to cooperative: %s" % sorted(set(policies())))
        for car in ("ego", "opp"):
            solver = counts(car)["solver"]
            rospy.loginfo("sim_race_ipopt_check: %s: %s", car, solver)
            self.assertEqual(solver["backend"], "ipopt")
            used = solver["converged"] + solver["capped"]
            self.assertGreater(solver["converged"], 0.5 * solver["solves"], solver)
            self.assertGreaterEqual(used, (1.0 - MAX_FALLBACK_SHARE) * solver["solves"], solver)


if __name__ == "__main__":
    rospy.init_node("sim_race_ipopt_check")
    rostest.rosrun("kmdkl_racing", "sim_race_ipopt_check", IpoptRace)
