#!/usr/bin/env python3
"""rostest node: a ROS race of the EV against two OVs. Every car drives; the EV's predictor predicts
each OV (its car id on the one opponent/prediction topic) and its MPCC plans against both; the second
OV's MPCC plans against the EV and the first OV; race_monitor's result.json has one entry per OV and
the EV's final position, and says at which real-time factor the race ran."""
import json
import sys
import time
import unittest
from pathlib import Path

import rospy
import rostest

from kmdkl_racing.msg import TrajectoryPrediction, VehicleState
from kmdkl_racing.paths import default_track_path
from kmdkl_racing.session.result import RaceResult
from kmdkl_racing.track import Track

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from rostest_helpers import Collector, Diagnostics, values, wait_until  # noqa: E402

CARS = ("ego", "opp", "opp2")
OPPONENTS = ("opp", "opp2")
STARTUP_S = 200.0      # wall s: the model loaded, three MPCCs' solvers built or loaded
MIN_PROGRESS_M = 3.0   # every car's centre-line progress in the race's 8 s (the passive OV drives slowest)
RESULT_S = 120.0       # wall s for the monitor to end the race and write its result


class MultiOpponentRace(unittest.TestCase):
    def test_the_ev_races_two_opponents_through_ros(self):
        track = Track.from_yaml(default_track_path())
        truth = {car: Collector("/sim/%s/ground_truth" % car, VehicleState) for car in CARS}
        plans = {car: Collector("/%s/plan" % car, TrajectoryPrediction) for car in CARS}
        predictions = Collector("/ego/opponent/prediction", TrajectoryPrediction)
        diagnostics = Diagnostics()

        def predicted():
            return {m.car_id for _, m in predictions.since(0.0)}

        self.assertTrue(wait_until(lambda: all(p.items for p in plans.values()) and set(OPPONENTS) <= predicted(),
                                   STARTUP_S),
                        "not every MPCC planned (%s) or not every OV was predicted (%s)"
                        % ({car: len(p.items) for car, p in plans.items()}, sorted(predicted())))
        self.assertEqual(predicted() - set(OPPONENTS), set(), "predictions of cars that are not OVs")
        self.assertTrue(all(m.car_id == car for car, collector in plans.items() for _, m in collector.since(0.0)),
                        "a plan that does not name its car")

        out = Path(rospy.get_param("~out"))
        deadline = time.monotonic() + RESULT_S
        while not (out / "result.json").is_file() and time.monotonic() < deadline and not rospy.is_shutdown():
            time.sleep(0.2)
        self.assertTrue((out / "result.json").is_file(), "race_monitor wrote no result in %.0f s" % RESULT_S)
        result = RaceResult.from_dict(json.loads((out / "result.json").read_text()), "result.json")
        rospy.loginfo("sim_race_multi_check: %s; real-time factor %.2f", result.summary_line(), result.real_time_factor)
        print("sim_race_multi real-time factor %.2f" % result.real_time_factor, flush=True)
        self.assertEqual([(o.car, o.policy) for o in result.opponents], [("ov", "aggressive"), ("ov2", "passive")])
        self.assertIn(result.ev_final_position, (1, 2, 3))
        self.assertTrue(all(o.predictions > 0 for o in result.opponents), [o.predictions for o in result.opponents])
        self.assertGreater(result.real_time_factor, 0.0)

        mpcc = {car: [status for _, status in sorted(diagnostics.matching("mpcc"), key=lambda item: item[0])
                      if status.hardware_id == car and "role" in values(status)] for car in CARS}
        for car in CARS:
            self.assertTrue(mpcc[car], "no diagnostics from %s's MPCC" % car)
        for car, collector in truth.items():
            stations = [m.s for _, m in collector.since(0.0)]
            # unwrapped: a car that starts past the line crosses it before its first lap is done
            progress = float(track.unwrap(stations)[-1] - stations[0])
            rospy.loginfo("sim_race_multi_check: %s made %.1f m of progress", car, progress)
            self.assertGreater(progress, MIN_PROGRESS_M, "%s made %.1f m of progress (s %.2f -> %.2f); its MPCC said %s"
                               % (car, progress, stations[0], stations[-1],
                                  sorted({(status.message, values(status).get("planned against"))
                                          for status in mpcc[car]})))
        # the EV plans against each OV while it is within the prediction radius: each at some time
        self.assertEqual(listed(mpcc["ego"][-1], "other cars"), set(OPPONENTS))
        self.assertEqual(set().union(*(listed(status, "planned against") for status in mpcc["ego"])), set(OPPONENTS))
        self.assertEqual(listed(mpcc["opp2"][-1], "other cars"), {"ego", "opp"})
        self.assertEqual(listed(mpcc["opp2"][-1], "planned against"), {"ego", "opp"})


def listed(status, key) -> set:
    """The car names of a diagnostics value listing them ("opp, opp2"; "none: ..." lists none)."""
    value = values(status).get(key, "")
    return set() if value.startswith("none") else {name.strip() for name in value.split(",") if name.strip()}


if __name__ == "__main__":
    rospy.init_node("sim_race_multi_check")
    rostest.rosrun("kmdkl_racing", "sim_race_multi_check", MultiOpponentRace)
