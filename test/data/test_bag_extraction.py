"""Bags -> datasets: resampling, dropouts, unindexed and truncated bags, CLI errors, with both readers
(ROS's rosbag and the pure-Python rosbags), and a bag extracted identically without ROS on the path."""
import os
import shutil

import numpy as np
import pytest

rosbag = pytest.importorskip("rosbag", reason="rosbag comes with the ROS set-up of `make test`")
import rospy  # noqa: E402  (rospy.Time only; no master needed)

from kmdkl_racing.cli import main  # noqa: E402
from kmdkl_racing.data.bag import BagError, read_prediction_stream, read_state_streams, streams_to_races  # noqa: E402
from kmdkl_racing.data.dataset import read_dataset  # noqa: E402
from bag_helpers import extract_both_ways  # noqa: E402
from kmdkl_racing.prediction.training_data import load_windows  # noqa: E402
from kmdkl_racing.msg import VehicleState  # noqa: E402
from kmdkl_racing.prediction.features import FeatureSpec  # noqa: E402


READERS = ["rosbag", "rosbags"]


@pytest.fixture(params=READERS)
def reader(request):
    if request.param == "rosbags":
        pytest.importorskip("rosbags", reason="rosbags is pinned in requirements.txt")
    return request.param


def state_message(track, car, stamp, s, e_lat, speed=1.5):
    x, y, psi = track.to_cartesian(track.wrap(s), e_lat, 0.0)
    message = VehicleState(car_id=car, x=float(x), y=float(y), psi=float(psi), v_lon=speed,
                           s=float(track.wrap(s)), e_lat=e_lat, lap=int(s // track.length))
    message.header.stamp = rospy.Time.from_sec(stamp)
    return message


def write_race_bag(track, path, seconds=10.0, rate=50.0, t0=1000.0, gap=None, leave_open=False):
    bag = rosbag.Bag(str(path), "w", chunk_threshold=16 * 1024)  # many chunks, like a long recording
    for i in range(int(seconds * rate)):
        t = i / rate
        if gap and gap[0] <= t < gap[1]:
            continue
        stamp = t0 + t
        bag.write("/ego/state", state_message(track, "ego", stamp, 1.6 * t, -0.2), rospy.Time.from_sec(stamp))
        bag.write("/ego/opponent/state", state_message(track, "opp", stamp + 0.003, 2.0 + 1.5 * t, 0.2),
                  rospy.Time.from_sec(stamp + 0.003))
    if leave_open:
        bag._file.flush()
        return bag
    bag.close()
    return None


def test_a_bag_becomes_a_dataset_with_the_expected_windows(track, tmp_path, reader):
    write_race_bag(track, tmp_path / "race.bag", seconds=10.0)
    assert main(["extract-bag", str(tmp_path / "race.bag"), "--out", str(tmp_path / "data"), "--reader", reader]) == 0
    metadata, races = read_dataset(tmp_path / "data")
    assert len(races) == 1 and metadata["dt"] == 0.05
    duration = races[0].arrays["t"][-1]
    assert duration == pytest.approx(9.98 - 0.003, abs=0.06)
    assert np.allclose(races[0].arrays["ov_frenet"][:, 1], 0.2, atol=1e-3)  # chords of arcs
    z, y, _ = load_windows([tmp_path / "data"], track, FeatureSpec())
    samples = len(races[0])
    assert len(y) == samples - 2 * 9 - 2  # every start of a full 10-step history with a target
    assert np.allclose(y[:, 0], 0.15, atol=5e-3)  # resampling cuts the corners at segment joints slightly


def test_a_dropout_splits_the_race(track, tmp_path, reader):
    write_race_bag(track, tmp_path / "gap.bag", seconds=12.0, gap=(5.0, 6.0))
    ev, ov, _ = read_state_streams([str(tmp_path / "gap.bag")], "/ego/state", "/ego/opponent/state", reader)
    races = streams_to_races(track, ev, ov, 0.05, 0.25, 2.0, "gap.bag")
    assert len(races) == 2
    assert races[0].arrays["t"][-1] == pytest.approx(5.0, abs=0.1)
    assert races[1].arrays["t"][-1] == pytest.approx(6.0, abs=0.1)


def test_an_unindexed_bag_is_reindexed_with_a_warning(track, tmp_path, reader):
    open_bag = write_race_bag(track, tmp_path / "live.bag", seconds=6.0, leave_open=True)
    shutil.copyfile(tmp_path / "live.bag", tmp_path / "killed.bag")
    open_bag.close()
    ev, ov, reports = read_state_streams([str(tmp_path / "killed.bag")], "/ego/state", "/ego/opponent/state", reader)
    assert any("not indexed" in w for w in reports[0].warnings)
    assert len(ev.stamps) > 200 and len(ov.stamps) > 200


def test_a_truncated_bag_is_read_as_far_as_it_goes(track, tmp_path, reader):
    write_race_bag(track, tmp_path / "full.bag", seconds=8.0)
    size = os.path.getsize(tmp_path / "full.bag")
    with open(tmp_path / "full.bag", "rb") as source, open(tmp_path / "cut.bag", "wb") as cut:
        cut.write(source.read(size // 2))
    ev, ov, reports = read_state_streams([str(tmp_path / "cut.bag")], "/ego/state", "/ego/opponent/state", reader)
    assert reports[0].warnings, "losing half the bag must be reported"
    assert 100 < len(ev.stamps) < 400


def test_bad_bags_give_clear_errors(track, tmp_path, capsys, reader):
    with pytest.raises(SystemExit) as exit_info:
        main(["extract-bag", str(tmp_path / "missing.bag"), "--out", str(tmp_path / "d")])
    assert exit_info.value.code == 2 and "does not exist" in capsys.readouterr().err
    (tmp_path / "junk.bag").write_bytes(b"not a bag at all")
    with pytest.raises(BagError, match="cannot open bag"):
        read_state_streams([str(tmp_path / "junk.bag")], "/ego/state", "/ego/opponent/state", reader)
    write_race_bag(track, tmp_path / "race.bag", seconds=3.0)
    with pytest.raises(BagError, match="need state messages of both cars"):
        ev, ov, _ = read_state_streams([str(tmp_path / "race.bag")], "/ego/state", "/nobody", reader)
        streams_to_races(track, ev, ov, 0.05, 0.25, 2.0, "race.bag")


def test_non_finite_states_are_counted_and_reported(track, tmp_path, reader):
    bag = rosbag.Bag(str(tmp_path / "nan.bag"), "w")
    for i in range(100):
        stamp = 1000.0 + i / 50.0
        message = state_message(track, "ego", stamp, 1.6 * i / 50.0, -0.2)
        if i % 10 == 0:
            message.x = float("nan")
        bag.write("/ego/state", message, rospy.Time.from_sec(stamp))
        bag.write("/ego/opponent/state", state_message(track, "opp", stamp, 2.0 + 1.5 * i / 50.0, 0.2),
                  rospy.Time.from_sec(stamp))
    bag.close()
    ev, ov, reports = read_state_streams([str(tmp_path / "nan.bag")], "/ego/state", "/ego/opponent/state", reader)
    assert len(ev.stamps) == 90 and ev.non_finite == 10 and ov.non_finite == 0
    assert any("dropped 10 state(s) with NaN" in w for w in reports[0].warnings)


@pytest.mark.parametrize("dt", ["0.3", "0.03", "0"])
def test_a_step_that_does_not_divide_the_model_step_is_refused(track, tmp_path, capsys, dt):
    write_race_bag(track, tmp_path / "race.bag", seconds=3.0)
    with pytest.raises(SystemExit) as exit_info:
        main(["extract-bag", str(tmp_path / "race.bag"), "--out", str(tmp_path / "d"), "--dt", dt])
    assert exit_info.value.code == 2 and "must divide the model step" in capsys.readouterr().err


@pytest.mark.parametrize("compression", ["none", "lz4", "bz2"])
def test_both_readers_give_identical_streams(track, tmp_path, compression):
    pytest.importorskip("rosbags", reason="rosbags is pinned in requirements.txt")
    bag = rosbag.Bag(str(tmp_path / "race.bag"), "w", compression=compression, chunk_threshold=16 * 1024)
    for i in range(400):
        stamp = 1000.0 + i / 50.0 + 1e-9 * (i % 7)  # nanoseconds that a float32 or a rounding would lose
        bag.write("/ego/state", state_message(track, "ego", stamp, 1.6 * i / 50.0, -0.2), rospy.Time.from_sec(stamp))
        bag.write("/ego/opponent/state", state_message(track, "opp", stamp, 2.0 + 1.5 * i / 50.0, 0.2),
                  rospy.Time.from_sec(stamp))
    bag.close()
    read = {name: read_state_streams([str(tmp_path / "race.bag")], "/ego/state", "/ego/opponent/state", name)
            for name in READERS}
    for index in (0, 1):
        for a, b in zip(read["rosbag"][index].arrays(), read["rosbags"][index].arrays()):
            assert a.dtype == b.dtype and np.array_equal(a, b)
    assert read["rosbag"][2][0].messages == read["rosbags"][2][0].messages == {"/ego/state": 400, "/ego/opponent/state": 400}


def test_a_bag_is_extracted_identically_without_ros(track, tmp_path):
    pytest.importorskip("rosbags", reason="rosbags is pinned in requirements.txt")
    write_race_bag(track, tmp_path / "race.bag", seconds=8.0, gap=(3.0, 3.5))
    metadata = extract_both_ways(tmp_path / "race.bag", tmp_path)
    assert len(metadata["races"]) == 2


def prediction_messages(track, stamp, scale, calibrated=True):
    """A KM-DKL prediction of the OV of `write_race_bag` (2 m ahead, 1.5 m/s, e_lat 0.2) made at
    `stamp`, with a 5 cm circle times `scale` (before the calibration fields: `calibrated` False)."""
    from kmdkl_racing.prediction.base import distribution_with_fixed_circle
    from kmdkl_racing.ros.conversions import prediction_to_msg

    t = stamp - 1000.0 + 0.1 * np.arange(1, 13)
    mean = np.column_stack([track.wrap(2.0 + 1.5 * t), np.full(12, 0.2), np.zeros(12), np.full(12, 1.5)])
    distribution = distribution_with_fixed_circle(track, "kmdkl", stamp, 0.1, mean, 0.05 * np.sqrt(scale))
    if calibrated:
        distribution.covariance_scale, distribution.calibration = np.full(12, scale), "online"
        distribution.ood_score, distribution.ood_flag = 0.8, True
    return prediction_to_msg(distribution, "map")


@pytest.mark.parametrize("reader", ["rosbag", "rosbags"])
def test_recorded_predictions_old_and_new_are_extracted_and_scored(track, tmp_path, reader, capsys,
                                                                   old_prediction_class):
    if reader == "rosbags":
        pytest.importorskip("rosbags")
    for name, calibrated in (("new", True), ("old", False)):  # one bag recorded before the calibration fields
        bag = write_race_bag(track, tmp_path / ("%s.bag" % name), seconds=6.0, leave_open=True)
        for i in range(40):
            stamp = 1000.0 + 0.1 * i
            message = prediction_messages(track, stamp, 4.0, calibrated)
            if not calibrated:
                message = old_prediction_class(**{key: getattr(message, key) for key in old_prediction_class.__slots__})
            bag.write("/ego/opponent/prediction", message, rospy.Time.from_sec(stamp))
        bag.close()
        assert main(["extract-bag", str(tmp_path / ("%s.bag" % name)), "--out", str(tmp_path / name), "--reader",
                     reader, "--prediction-topic", "/ego/opponent/prediction"]) == 0
    new, old = (np.load(tmp_path / name / "predictions.npz") for name in ("new", "old"))
    assert new["pred_xy_mean"].shape == (40, 12, 2) and new["pred_xy_cov"].shape == (40, 12, 2, 2)
    np.testing.assert_array_equal(new["pred_covariance_scale"], 4.0)
    np.testing.assert_array_equal(new["pred_ood_score"], 0.8)
    assert set(new["pred_calibration"]) == {"online"} and new["pred_ood_flag"].all()
    np.testing.assert_array_equal(old["pred_covariance_scale"], 1.0)     # read as not recalibrated
    np.testing.assert_array_equal(old["pred_ood_score"], -1.0)
    assert set(old["pred_calibration"]) == {"none"} and not old["pred_ood_flag"].any()
    np.testing.assert_allclose(old["pred_xy_cov"], new["pred_xy_cov"])
    out = capsys.readouterr().out
    assert "40 prediction(s) of /ego/opponent/prediction (calibration online)" in out
    assert "(calibration none)" in out
    # the predicted means are the OV's path: every true position lies inside both ellipses
    assert out.count("1-sigma 1.00, 2-sigma 1.00") == 2 and "OOD flag up 100 %" in out


def test_bags_are_kept_apart(track, tmp_path, reader):
    """Two recordings whose stamps overlap (two simulator runs from t = 1000 s) are two races."""
    write_race_bag(track, tmp_path / "a.bag", seconds=6.0)
    write_race_bag(track, tmp_path / "b.bag", seconds=6.0)
    assert main(["extract-bag", str(tmp_path / "a.bag"), str(tmp_path / "b.bag"), "--out", str(tmp_path / "d"),
                 "--reader", reader]) == 0
    metadata, races = read_dataset(tmp_path / "d")
    assert len(races) == 2
    for race in races:
        steps = np.hypot(*np.diff(race.arrays["ev_state"][:, :2], axis=0).T)
        assert np.max(steps) < 0.2, "an interleaved race jumps"


def test_a_stamp_reset_inside_a_bag_splits_it_with_a_warning(track, tmp_path, reader):
    bag = rosbag.Bag(str(tmp_path / "reset.bag"), "w")
    record = 5000.0
    for run in range(2):  # the simulator restarted: its clock starts at 1000 s again
        for i in range(300):
            t = i / 50.0
            record += 0.02
            for topic, car, s, e_lat in (("/ego/state", "ego", 1.6 * t, -0.2), ("/ego/opponent/state", "opp",
                                                                                  2.0 + 1.5 * t, 0.2)):
                bag.write(topic, state_message(track, car, 1000.0 + t, s, e_lat), rospy.Time.from_sec(record))
    bag.close()
    assert main(["extract-bag", str(tmp_path / "reset.bag"), "--out", str(tmp_path / "d"), "--reader", reader]) == 0
    metadata, races = read_dataset(tmp_path / "d")
    assert len(races) == 2
    assert any("stamps go back 1 time" in warning for warning in metadata["warnings"])
    for race in races:
        assert race.arrays["t"][-1] == pytest.approx(5.98, abs=0.06)


def test_a_race_of_several_ovs_is_extracted_for_the_ov_named(track, tmp_path, reader, capsys):
    """The EV's opponent/state carries every OV's state: one OV's dataset must not jump between them."""
    bag = rosbag.Bag(str(tmp_path / "multi.bag"), "w")
    for i in range(250):
        stamp = 1000.0 + i / 50.0
        t = i / 50.0
        bag.write("/ego/state", state_message(track, "ego", stamp, 1.6 * t, -0.2), rospy.Time.from_sec(stamp))
        for car, start, e_lat in (("opp", 2.0, 0.2), ("opp2", 6.0, -0.3)):
            bag.write("/ego/opponent/state", state_message(track, car, stamp + 0.003, start + 1.5 * t, e_lat),
                      rospy.Time.from_sec(stamp + 0.003))
    for i in range(30):  # the EV's predictions of both OVs on its one topic: 30 of opp, 15 of opp2
        for car in ("opp", "opp2") if i % 2 == 0 else ("opp",):
            message = prediction_messages(track, 1000.0 + 0.1 * i, 1.0)
            message.car_id = car
            bag.write("/ego/opponent/prediction", message, rospy.Time.from_sec(1000.0 + 0.1 * i))
    bag.close()
    out = str(tmp_path / "data")
    for extra, reason in (([], "several cars (opp: 250, opp2: 250): choose the OV with --ov-car"),
                          (["--ov-car", "opp3"], "no state of car 'opp3'")):
        with pytest.raises(SystemExit) as exit_info:  # the command line's clear error
            main(["extract-bag", str(tmp_path / "multi.bag"), "--out", out, "--reader", reader] + extra)
        assert exit_info.value.code == 2 and reason in capsys.readouterr().err
    assert main(["extract-bag", str(tmp_path / "multi.bag"), "--out", out, "--reader", reader, "--ov-car", "opp2",
                 "--prediction-topic", "/ego/opponent/prediction"]) == 0
    _, races = read_dataset(tmp_path / "data")
    assert len(races) == 1 and np.allclose(races[0].arrays["ov_frenet"][:, 1], -0.3, atol=1e-3)
    assert "15 prediction(s) of /ego/opponent/prediction" in capsys.readouterr().out
    with pytest.raises(BagError, match=r"the predictions of several cars \(opp: 30, opp2: 15\)"):
        read_prediction_stream([str(tmp_path / "multi.bag")], "/ego/opponent/prediction", reader)
