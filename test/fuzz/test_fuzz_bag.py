"""Fuzzing the bag reader (data.bag, what `kmdkl-racing extract-bag` and the replay commands read):
a recorded race bag cut off anywhere, bytes overwritten anywhere, garbage appended, or no bag at all.
Both readers (ROS's rosbag, the pure-Python rosbags) either read what they can, with the damage in the
report's warnings, or refuse the file with a BagError (an InputError: one clear line from the CLI);
turning what they read into races never fails in any other way either."""
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from fuzzing import examples
from kmdkl_racing.data.bag import BagError, read_prediction_stream, read_state_streams, streams_to_races
from kmdkl_racing.paths import default_track_path
from kmdkl_racing.track import Track

rosbag = pytest.importorskip("rosbag", reason="writing the bag that is fuzzed needs the ROS set-up of `make test`")
import rospy  # noqa: E402  (rospy.Time only)

from kmdkl_racing.msg import TrajectoryPrediction, VehicleState  # noqa: E402

TRACK = Track.from_yaml(default_track_path())
SCRATCH = Path(tempfile.mkdtemp(prefix="kmdkl_fuzz_bag_"))
TOPICS = ("/ego/state", "/ego/opponent/state")


def write_bag(path: Path, compression: str = "none", seconds: float = 3.0, rate: float = 20.0) -> bytes:
    """A short race of both cars' VehicleState in many small chunks; returns the file's bytes."""
    bag = rosbag.Bag(str(path), "w", compression=compression, chunk_threshold=2048)
    for i in range(int(seconds * rate)):
        stamp = 1000.0 + i / rate
        for topic, car, s in ((TOPICS[0], "ego", 1.5 * i / rate), (TOPICS[1], "opp", 2.0 + 1.4 * i / rate)):
            x, y, psi = TRACK.to_cartesian(TRACK.wrap(s), 0.1, 0.0)
            message = VehicleState(car_id=car, x=float(x), y=float(y), psi=float(psi), v_lon=1.5, s=float(s),
                                   covariance=[0.0] * 36)
            message.header.stamp = rospy.Time.from_sec(stamp)
            bag.write(topic, message, rospy.Time.from_sec(stamp))
    bag.close()
    return path.read_bytes()


BAGS = {compression: write_bag(SCRATCH / ("race_%s.bag" % compression), compression)
        for compression in ("none", "lz4", "bz2")}
LZ4_DAMAGED = BAGS["lz4"][:BAGS["lz4"].index(b"compression=lz4") + 80] + b"\xff" * 8 \
    + BAGS["lz4"][BAGS["lz4"].index(b"compression=lz4") + 88:]


@st.composite
def damaged(draw):
    """A recorded bag's bytes, damaged as a killed recorder, a bad disk or a wrong file leave them."""
    data = bytearray(BAGS[draw(st.sampled_from(sorted(BAGS)))])
    damage = draw(st.sampled_from(["cut", "overwrite", "cut and overwrite", "append", "garbage", "header only"]))
    if damage == "garbage":
        return draw(st.binary(max_size=300))
    if damage == "header only":
        return b"#ROSBAG V2.0\n" + draw(st.binary(max_size=300))
    if "overwrite" in damage:
        for _ in range(draw(st.integers(1, 8))):
            at = draw(st.integers(0, len(data) - 1))
            chunk = draw(st.binary(min_size=1, max_size=8))
            data[at:at + len(chunk)] = chunk
    if "cut" in damage:
        del data[draw(st.integers(0, len(data))):]
    if damage == "append":
        data += draw(st.binary(min_size=1, max_size=64))
    return bytes(data)


def read_or_refuse(path: Path, reader: str):
    """The streams and reports read from `path`, or None where it was refused with a BagError naming it."""
    try:
        ev, ov, reports = read_state_streams([str(path)], TOPICS[0], TOPICS[1], reader)
    except BagError as error:
        assert str(path) in str(error), error
        return None
    assert len(reports) == 1 and reports[0].path == str(path)
    return ev, ov, reports[0]


@pytest.mark.parametrize("reader", ["rosbag", "rosbags"])
@examples(60, slow=True)
@given(data=damaged())
@example(data=b"\x80")  # rosbags: a UnicodeDecodeError where the version line should be
@example(data=LZ4_DAMAGED)  # rosbags: lz4's RuntimeError from a damaged chunk
@example(data=BAGS["none"][:13])  # the bag's version line only
def test_a_damaged_bag_is_read_up_to_the_damage_or_refused_clearly(reader, data):
    if reader == "rosbags":
        pytest.importorskip("rosbags", reason="rosbags is pinned in requirements.txt")
    path = SCRATCH / ("damaged_%s.bag" % reader)
    path.write_bytes(data)
    read = read_or_refuse(path, reader)
    if read is None:
        return
    ev, ov, report = read
    assert sum(report.messages.values()) <= len(ev.stamps) + len(ov.stamps) + ev.non_finite + ov.non_finite
    for stream in (ev, ov):
        assert len(stream.stamps) == len(stream.states) == len(stream.laps) == len(stream.recorded)
        assert all(np.all(np.isfinite(state)) for state in stream.states)
    try:
        races = streams_to_races(TRACK, ev, ov, 0.05, 0.25, 1.0, str(path))
    except BagError as error:
        assert str(path) in str(error)
        return
    for race in races:
        assert np.all(np.isfinite(race.arrays["ev_frenet"])) and np.all(np.isfinite(race.arrays["ov_frenet"]))


# ---------------------------------------------------------------------- what fuzzing found (fixed)
@pytest.mark.parametrize("reader", ["rosbag", "rosbags"])
def test_a_topic_of_another_message_type_is_refused_naming_it(reader, tmp_path):
    """`extract-bag --ev-topic` naming a topic of another type, or `--prediction-topic` naming a state
    topic, were a TypeError traceback (float() of a list, len() of a float)."""
    if reader == "rosbags":
        pytest.importorskip("rosbags", reason="rosbags is pinned in requirements.txt")
    path = SCRATCH / "race_none.bag"
    with pytest.raises(BagError, match="bag %s: /ego/state holds kmdkl_racing/(msg/)?VehicleState messages, not "
                                       "kmdkl_racing/TrajectoryPrediction" % re.escape(str(path))):
        read_prediction_stream([str(path)], TOPICS[0], reader)
    bag = rosbag.Bag(str(tmp_path / "plan.bag"), "w")
    bag.write("/ego/plan", TrajectoryPrediction(x=[1.0], y=[2.0]), rospy.Time.from_sec(1.0))
    bag.write(TOPICS[1], VehicleState(covariance=[0.0] * 36), rospy.Time.from_sec(1.0))
    bag.close()
    with pytest.raises(BagError, match="/ego/plan holds kmdkl_racing/(msg/)?TrajectoryPrediction messages, not "
                                       "kmdkl_racing/VehicleState"):
        read_state_streams([str(tmp_path / "plan.bag")], "/ego/plan", TOPICS[1], reader)
