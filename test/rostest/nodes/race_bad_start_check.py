#!/usr/bin/env python3
"""rostest node: faults at start (docs/operations/faults.md). A model that does not load: the predictor runs
CAV, its diagnostics say ERROR "model failed to load" from the first report on, every message's
predictor field reads "kmdkl->cav (model failed to load: ...)". A corrupt solver cache: the MPCCs
rebuild and race. An unknown predictor, an unknown private parameter, an ill-typed one: the node
does not start (its fatal line, naming the parameter, is checked in the output by
test_race_faults_ros.py). Then a few seconds of racing without a major collision."""
import sys
import unittest

import rospy
import rostest

from kmdkl_racing.msg import TrajectoryPrediction

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from fault_tools import DiagnosticsLog, RaceWatch, node_pid, sim_sleep  # noqa: E402
from rostest_helpers import Collector, wait_until  # noqa: E402

STARTUP_S = 400.0  # wall: the solver is rebuilt from a corrupt cache
REFUSED = ("/typo/predictor", "/typo/state_exchange", "/typo/mpcc")


class BadStart(unittest.TestCase):
    def test_bad_model_corrupt_cache_and_bad_parameters(self):
        diagnostics = DiagnosticsLog()
        race = RaceWatch(18.025)
        plans = {car: Collector("/%s/plan" % car, TrajectoryPrediction) for car in ("ego", "opp")}
        predictions = Collector("/ego/opponent/prediction", TrajectoryPrediction)
        self.assertTrue(wait_until(lambda: all(p.items for p in plans.values()), STARTUP_S),
                        "the MPCCs did not start from the corrupt cache")
        for node in REFUSED:
            self.assertIsNone(node_pid(node), "%s started despite its bad parameter" % node)
        self.assertTrue(wait_until(lambda: predictions.items, 60.0), "no predictions")
        first = diagnostics.first(0, "ego/predictor: prediction", "OK")
        self.assertIsNotNone(first)
        self.assertEqual(first[2], 2, "the first predictor status is not an ERROR: %s" % (first,))
        self.assertIn("model failed to load", first[3])
        sim_sleep(5.0)
        labels = {m.predictor for _, m in predictions.since(0.0)}
        self.assertTrue(labels and all(label.startswith("kmdkl->cav (model failed to load: ") for label in labels),
                        labels)
        print("BADSTART predictor label %s; diagnostics %r" % (sorted(labels)[0], first[3]), flush=True)
        self.assertGreater(race.at("ego"), 3.0, "the EV did not race")
        self.assertEqual(race.majors(), [])


if __name__ == "__main__":
    rospy.init_node("race_bad_start_check")
    rostest.rosrun("kmdkl_racing", "race_bad_start_check", BadStart)
