"""The whole ROS stack racing one lap (sim_race.test), recorded, and the bag turned into a dataset, the
same with and without ROS on the Python path, and both cars' estimators replayed from its raw sensors."""
import json

import pytest

from bag_helpers import extract_both_ways, run_without_ros
from test_rostests import STACK, run_rostest

# what record.launch must have caught to replay the estimator, the predictor and the MPCC
REPLAY_TOPICS = ["/ego/tracked_pose", "/ego/imu", "/ego/wheel_odom", "/opp/tracked_pose", "/opp/imu", "/opp/wheel_odom",
                 "/ego/odom", "/ego/state", "/opp/state", "/ego/opponent/state", "/opp/opponent/state",
                 "/ego/plan", "/opp/plan", "/ego/opponent/prediction", "/ego/command", "/opp/command",
                 "/ego/vesc/high_level/ackermann_cmd_mux/input/nav_0", "/opp/vesc/high_level/ackermann_cmd_mux/input/nav_0",
                 "/tf", "/tf_static", "/diagnostics", "/rosout", "/ego/mpcc/parameter_updates",
                 "/ego/predictor/parameter_updates", "/sim/ego/ground_truth", "/sim/opp/ground_truth"]


pytestmark = STACK  # the whole stack: one at a time (test_rostests.py)


@pytest.mark.ros
@pytest.mark.slow
def test_a_recorded_ros_race_becomes_a_dataset(tmp_path, track):
    run_rostest("sim_race.test", tmp_path, "bag:=%s" % (tmp_path / "sim_race"), timeout=600)
    bag = tmp_path / "sim_race.bag"
    assert bag.is_file(), "record.launch wrote no bag: %s" % sorted(p.name for p in tmp_path.iterdir())
    import rosbag

    with rosbag.Bag(str(bag)) as recorded:
        topics = recorded.get_type_and_topic_info().topics
    missing = [topic for topic in REPLAY_TOPICS if topic not in topics]
    assert missing == [], "record.launch missed %s; it has %s" % (missing, sorted(topics))
    assert not [topic for topic in topics if "marker" in topic]
    metadata = extract_both_ways(bag, tmp_path, "--ev-topic", "/sim/ego/ground_truth",
                                 "--ov-topic", "/sim/opp/ground_truth")
    assert metadata["warnings"] == []
    out = tmp_path / "without_ros"
    from kmdkl_racing.prediction.training_data import load_windows
    from kmdkl_racing.prediction.features import FeatureSpec

    z, y, _ = load_windows([out], track, FeatureSpec())
    samples = sum(race["samples"] for race in metadata["races"])
    duration = sum((race["samples"] - 1) * metadata["dt"] for race in metadata["races"])
    # windows: every 20 Hz sample with 0.9 s of history before it and 0.1 s after it
    assert len(y) == samples - 20 * len(metadata["races"])
    assert abs(len(y) - (duration - 1.0) / metadata["dt"]) <= 2 * len(metadata["races"])
    assert duration > 5.0  # the lap and the time before it (both MPCCs starting)
    # the estimators replayed from the bag's raw sensors, without ROS: they reproduce what the cars estimated
    for car in ("ego", "opp"):
        result = json.loads(run_without_ros("replay-estimator", bag, "--car", car, "--json"))
        assert result["reader"] == "rosbags" and result["estimates"] > 500 and result["warnings"] == []
        assert result["vs_recorded"]["pos_rmse_m"] < 0.01, result
        assert result["vs_truth"]["pos_rmse_m"] < 0.03, result
