"""Recorded rosbags -> the dataset format, so real-car recordings train with `kmdkl-racing train`.

The EV's and the OV's `kmdkl_racing/VehicleState` streams are resampled onto one fixed time
grid (linear interpolation; headings unwrapped, s recomputed from the interpolated pose
against the track). A gap longer than `max_gap` in either stream splits the recording into
separate races, so that no training window straddles a dropout. A bag whose recording was
killed (no index) is re-indexed on a temporary copy or read record by record; a truncated bag
is read up to the damage; both are reported with how much was lost.

Bags are kept apart: each bag is its own recording (two simulator bags both starting at t = 1 s
must not interleave into one "race" with jumps; `read_state_streams` per bag), and inside a bag
a stamp that goes back by more than RESET_TOLERANCE (a restarted simulator, a looped clock)
starts a new recording, with a warning (`split_at_resets`).

Two readers, the same messages: `rosbag` (ROS's, where ROS is installed) and `rosbags` (the
pure-Python package from PyPI, which takes the message definitions from the bag itself, so a
laptop without ROS reads a car's bags). `reader="auto"` takes rosbag where it can be imported.
"""
import bz2
import importlib
import io
import logging
import os
import shutil
import struct
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np

from ..errors import InputError
from ..track import Track, wrap_angle
from .dataset import RaceRecord

LOG = logging.getLogger(__name__)
STATE_FIELDS = ("x", "y", "psi", "v_lon", "v_lat", "w_z")
READERS = ("auto", "rosbag", "rosbags")
RESET_TOLERANCE = 1.0  # s a stamp may go back (out-of-order delivery) before it counts as a clock reset


class BagError(InputError):
    """A bag that cannot be used at all (missing, not a bag, no state messages)."""


def stamp_seconds(stamp) -> float:
    """Seconds of a message's stamp, from either reader's time type (genpy: secs/nsecs, rosbags: sec/nanosec)."""
    if hasattr(stamp, "secs"):
        return float(stamp.secs) + float(stamp.nsecs) / 1e9
    return float(stamp.sec) + float(stamp.nanosec) / 1e9


def message_type(message) -> str:
    """The ROS type of a message of either reader (genpy: _type, rosbags: __msgtype__)."""
    return str(getattr(message, "_type", None) or getattr(message, "__msgtype__", None) or type(message).__name__)


@dataclass
class StateStream:
    """Time-stamped Cartesian states and lap counts of one car from a bag."""

    stamps: List[float] = field(default_factory=list)
    states: List[List[float]] = field(default_factory=list)
    laps: List[int] = field(default_factory=list)
    non_finite: int = 0
    recorded: List[float] = field(default_factory=list)  # the bag's record time of each message
    wrong_type: Optional[str] = None  # the type of a message on the topic that is no VehicleState
    car: str = ""  # only this car's states are kept ("": every state on the topic)
    cars: Dict[str, int] = field(default_factory=dict)  # car id -> states read on the topic (kept or not)

    def add(self, message, recorded: Optional[float] = None) -> None:
        try:
            values = [float(getattr(message, name)) for name in STATE_FIELDS]
            lap, stamp = int(message.lap), stamp_seconds(message.header.stamp)
        except (AttributeError, TypeError, ValueError):  # a topic of another type (read_state_streams says so)
            self.wrong_type = message_type(message)
            return
        car_id = str(getattr(message, "car_id", ""))
        self.cars[car_id] = self.cars.get(car_id, 0) + 1
        if self.car and car_id != self.car:
            return
        if not np.all(np.isfinite(values)):
            self.non_finite += 1
            return
        self.stamps.append(stamp)
        self.states.append(values)
        self.laps.append(lap)
        self.recorded.append(float(len(self.recorded)) if recorded is None else float(recorded))

    def resets(self, tolerance: float = RESET_TOLERANCE) -> List[float]:
        """Record times at which the stamps go back by more than `tolerance` (in recording order)."""
        order = np.argsort(self.recorded, kind="stable")
        resets, newest = [], -np.inf
        for i in order:
            stamp = self.stamps[i]
            if stamp < newest - tolerance:
                resets.append(self.recorded[i])
                newest = stamp
            else:
                newest = max(newest, stamp)
        return resets

    def between(self, start: float, stop: float) -> "StateStream":
        """The messages recorded in [start, stop)."""
        part = StateStream(non_finite=self.non_finite)
        for i, recorded in enumerate(self.recorded):
            if start <= recorded < stop:
                part.stamps.append(self.stamps[i])
                part.states.append(self.states[i])
                part.laps.append(self.laps[i])
                part.recorded.append(recorded)
        return part

    def extend(self, other: "StateStream") -> None:
        """Append `other`'s messages (several bags' states of one car, e.g. to score predictions)."""
        self.stamps += other.stamps
        self.states += other.states
        self.laps += other.laps
        self.recorded += other.recorded
        self.non_finite += other.non_finite

    def arrays(self):
        order = np.argsort(self.stamps, kind="stable")
        stamps = np.asarray(self.stamps)[order]
        keep = np.concatenate([[True], np.diff(stamps) > 0]) if stamps.size else np.zeros(0, bool)
        return stamps[keep], np.asarray(self.states)[order][keep], np.asarray(self.laps)[order][keep]


@dataclass
class BagReport:
    """What was read from one bag and what was lost."""

    path: str
    messages: Dict[str, int]
    warnings: List[str]
    reader: str = "rosbag"


def resolve_reader(reader: str = "auto") -> str:
    """The reader to use: `auto` is rosbag where ROS's Python packages can be imported, else rosbags."""
    if reader not in READERS:
        raise InputError("bag reader must be one of %s, got %r" % (", ".join(READERS), reader))
    if reader != "auto":
        return reader
    try:
        importlib.import_module("rosbag")
        return "rosbag"
    except ImportError:
        return "rosbags"


class _OpenBag:
    """One open bag of either reader: the messages on some topics, their expected counts, its damage errors."""

    warning: Optional[str] = None
    damage: Tuple[type, ...] = ()

    def expected(self, topics: Sequence[str]) -> Dict[str, int]:
        raise NotImplementedError

    def messages(self, topics: Sequence[str]) -> Iterator[Tuple[str, object, float]]:
        """(topic, message, time it was recorded in s) in the order of the recording."""
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class _RosbagBag(_OpenBag):
    """ROS's rosbag; an unindexed bag is re-indexed on a copy in `scratch_dir`."""

    def __init__(self, path: str, scratch_dir: str):
        import genpy
        import rosbag

        # a message whose bytes were damaged fails to deserialise (genpy), the rest is rosbag's or struct's
        self.damage = (rosbag.ROSBagException, genpy.MessageException, OSError, ValueError, EOFError, struct.error,
                       IndexError, KeyError, RuntimeError)
        try:
            self.bag = rosbag.Bag(path, "r")
        except rosbag.ROSBagUnindexedException:
            copy = os.path.join(scratch_dir, os.path.basename(path))
            shutil.copyfile(path, copy)
            bag = rosbag.Bag(copy, "a", allow_unindexed=True)
            try:
                for _ in bag.reindex():
                    pass
            except Exception as error:  # the tail of an unindexed recording may be cut mid-record
                LOG.debug("reindex of %s stopped: %s", path, error)
            bag.close()
            self.bag = rosbag.Bag(copy, "r")
            self.warning = "bag %s was not indexed (recording killed?): re-indexed a copy" % path
        except (rosbag.ROSBagException, OSError, ValueError) as error:
            raise BagError("cannot open bag %s: %s" % (path, error)) from error

    def expected(self, topics):
        info = self.bag.get_type_and_topic_info().topics
        return {topic: info[topic].message_count for topic in topics if topic in info}

    def messages(self, topics):
        for topic, message, t in self.bag.read_messages(topics=list(topics)):
            yield topic, message, t.to_sec()

    def close(self):
        self.bag.close()


def _rosbags_modules():
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.rosbag1 import ReaderError
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    except ImportError as error:
        raise BagError("reading bags without ROS needs the rosbags package, 0.10 or newer (pinned in "
                       "requirements.txt): %s" % error) from error
    return AnyReader, AnyReaderError, ReaderError, Stores, get_types_from_msg, get_typestore


class _RosbagsBag(_OpenBag):
    """The rosbags package (no ROS): its indexed reader, or the records in file order when the index is missing."""

    def __init__(self, path: str):
        AnyReader, AnyReaderError, ReaderError, _, _, _ = _rosbags_modules()
        from rosbags.serde import SerdeError
        from rosbags.typesys import TypesysError

        self.path = path
        # what rosbags and the decompressors raise on damaged bytes: their own errors (a message or a
        # message definition that does not parse included), struct's, UnicodeDecodeError (a ValueError),
        # lz4's RuntimeError and rosbags' format assertions
        self.damage = (ReaderError, AnyReaderError, SerdeError, TypesysError, _Damaged, OSError, ValueError, EOFError,
                       KeyError, IndexError, struct.error, RuntimeError, AssertionError)
        self.records = None
        try:
            self.reader = AnyReader([Path(path)])  # refuses a file it takes for no bag at all (no .bag suffix)
            self.reader.open()
        except AnyReaderError as error:
            text = str(error)
            if "not indexed" not in text and "index looks damaged" not in text:
                raise BagError("cannot open bag %s: %s" % (path, text)) from error
            self.reader = None
            self.records = _BagRecords(path)
            self.warning = "bag %s was not indexed (recording killed?): read its records in order" % path
        except self.damage as error:  # garbage where the bag's header and index should be
            raise BagError("cannot open bag %s: not a readable bag (%s: %s)"
                           % (path, type(error).__name__, error)) from error

    def expected(self, topics):
        if self.reader is None:
            return {}
        counts = {}
        for connection in self.reader.connections:
            if connection.topic in topics:
                counts[connection.topic] = counts.get(connection.topic, 0) + connection.msgcount
        return counts

    def messages(self, topics):
        if self.reader is None:
            yield from self.records.messages(topics)
            return
        connections = [c for c in self.reader.connections if c.topic in topics]
        if not connections:
            return
        for connection, t, raw in self.reader.messages(connections=connections):
            yield connection.topic, self.reader.deserialize(raw, connection.msgtype), _seconds(t)

    def close(self):
        if self.reader is not None:
            self.reader.close()


class _Damaged(Exception):
    """A record of a bag that ends early or does not parse."""


class _BagRecords:
    """The records of a ROS 1 bag (format 2.0) read in file order, without its index: what a killed
    recording leaves. Chunks (uncompressed, bz2 or lz4) are unpacked; the messages of the wanted
    topics are deserialised with the definitions the bag's connection records carry (rosbags)."""

    MESSAGE, BAG_HEADER, CHUNK, CONNECTION = 0x02, 0x03, 0x05, 0x07

    def __init__(self, path: str):
        _, _, _, Stores, self.get_types_from_msg, get_typestore = _rosbags_modules()
        self.path = path
        self.typestore = get_typestore(Stores.EMPTY)
        self.connections: Dict[int, Tuple[str, str]] = {}

    @staticmethod
    def _record(source) -> Optional[Tuple[Dict[bytes, bytes], bytes]]:
        """(header fields, data) of the next record of a file-like `source`; None at its clean end."""
        raw = source.read(4)
        if not raw:
            return None
        if len(raw) < 4:
            raise _Damaged("a record header's length is cut off")
        (header_length,) = struct.unpack("<I", raw)
        header = source.read(header_length)
        raw = source.read(4)
        if len(header) < header_length or len(raw) < 4:
            raise _Damaged("a record header is cut off")
        (data_length,) = struct.unpack("<I", raw)
        data = source.read(data_length)
        fields, index = {}, 0
        while index + 4 <= len(header):
            (length,) = struct.unpack_from("<I", header, index)
            name, _, value = header[index + 4:index + 4 + length].partition(b"=")
            fields[name] = value
            index += 4 + length
        if len(data) < data_length:
            return fields, _Cut(data)
        return fields, data

    def _connection(self, fields, data) -> None:
        conn = struct.unpack("<I", fields[b"conn"])[0]
        details = {}
        source = io.BytesIO(data)
        while True:
            length = source.read(4)
            if len(length) < 4:
                break
            name, _, value = source.read(struct.unpack("<I", length)[0]).partition(b"=")
            details[name.decode()] = value.decode()
        msgtype = _ros2_name(details["type"])
        if msgtype not in self.typestore.fielddefs:
            self.typestore.register(self.get_types_from_msg(details["message_definition"], msgtype))
        self.connections[conn] = (fields[b"topic"].decode(), msgtype)

    def _inner(self, source, topics):
        """The messages of the records of `source` (the file, or a chunk's data)."""
        while True:
            record = self._record(source)
            if record is None:
                return
            fields, data = record
            op = fields.get(b"op", b"\0")[0]
            if op == self.CHUNK:
                yield from self._inner(io.BytesIO(self._unpack(fields, data)), topics)
                if isinstance(data, _Cut):
                    raise _Damaged("the bag ends inside a chunk")
            elif isinstance(data, _Cut):
                raise _Damaged("the bag ends inside a record")
            elif op == self.CONNECTION:
                self._connection(fields, data)
            elif op == self.MESSAGE:
                conn = struct.unpack("<I", fields[b"conn"])[0]
                if conn not in self.connections:
                    raise _Damaged("a message of connection %d comes before its definition" % conn)
                topic, msgtype = self.connections[conn]
                if topic in topics:
                    secs, nsecs = struct.unpack("<II", fields[b"time"])
                    yield topic, self.typestore.deserialize_ros1(data, msgtype), float(secs) + float(nsecs) / 1e9

    @staticmethod
    def _unpack(fields, data) -> bytes:
        compression = fields.get(b"compression", b"none").decode()
        payload = bytes(data.data if isinstance(data, _Cut) else data)
        if compression == "none":
            return payload
        if isinstance(data, _Cut):
            return b""  # a cut compressed chunk cannot be unpacked
        if compression == "bz2":
            return bz2.decompress(payload)
        if compression == "lz4":
            import lz4.frame

            return lz4.frame.decompress(payload)
        raise _Damaged("unknown chunk compression %r" % compression)

    def messages(self, topics):
        with open(self.path, "rb") as source:
            if not source.readline().startswith(b"#ROSBAG V2.0"):
                raise _Damaged("not a ROS 1 bag of format 2.0")
            yield from self._inner(source, set(topics))


def _seconds(nanoseconds: int) -> float:
    """A rosbags time (integer ns) as genpy's to_sec() gives it for the same secs/nsecs."""
    secs, nsecs = divmod(int(nanoseconds), 1000000000)
    return float(secs) + float(nsecs) / 1e9


def _ros2_name(msgtype: str) -> str:
    """rosbags' name of a ROS 1 message type: pkg/Type -> pkg/msg/Type."""
    package, _, name = msgtype.partition("/")
    return msgtype if "/msg/" in msgtype or not name else "%s/msg/%s" % (package, name)


class _Cut:
    """The part of a record's data that is in the file when the file ends inside it."""

    def __init__(self, data: bytes):
        self.data = data


def _open_bag(path: str, reader: str, scratch_dir: str) -> _OpenBag:
    if not os.path.isfile(path):
        raise BagError("bag %s does not exist" % path)
    return _RosbagBag(path, scratch_dir) if reader == "rosbag" else _RosbagsBag(path)


def read_messages(paths: Sequence[str], topics: Sequence[str], reader: str = "auto", on_message=None):
    """Every message on `topics` of the bags, as `on_message(topic, message, recorded_at)` in recording
    order (default: collected into a list of (recorded_at, topic, message)); with a BagReport per bag.
    The messages are the reader's own objects (genpy's or rosbags'): same field names, stamps through
    `stamp_seconds`."""
    reader = resolve_reader(reader)
    collected: List[Tuple[float, str, object]] = []
    if on_message is None:
        def on_message(topic, message, recorded_at):
            collected.append((recorded_at, topic, message))
    reports = []
    scratch = tempfile.mkdtemp(prefix="kmdkl_bag_")
    try:
        for path in paths:
            bag = _open_bag(path, reader, scratch)
            warnings = [bag.warning] if bag.warning else []
            counts = {topic: 0 for topic in topics}
            expected = {}
            try:
                expected = bag.expected(list(counts))
                for topic, message, recorded_at in bag.messages(list(counts)):
                    counts[topic] += 1
                    on_message(topic, message, recorded_at)
            except bag.damage as error:
                warnings.append("bag %s is damaged: read stopped after %d/%s messages (%s)"
                                % (path, sum(counts.values()), sum(expected.values()) if expected else "?", error))
            finally:
                bag.close()
            for topic, count in counts.items():
                if expected.get(topic, count) > count and not any("damaged" in w for w in warnings):
                    warnings.append("bag %s: read %d of %d messages on %s" % (path, count, expected[topic], topic))
            reports.append(BagReport(path, counts, warnings, reader))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return collected, reports


def read_state_streams(paths: Sequence[str], ev_topic: str, ov_topic: str, reader: str = "auto",
                       ov_car: str = ""):
    """The EV and OV state streams of all bags, with a report per bag (one race per bag: call it
    for each bag, as extract-bag does; `split_at_resets` cuts a bag whose clock restarted).

    A race of several OVs records all their states on the EV's one `opponent/state`, told apart by
    their car id: `ov_car` keeps that OV's; without it a topic that carries several cars is refused
    (one OV's dataset would jump between the cars)."""
    streams = {ev_topic: StateStream(), ov_topic: StateStream(car=ov_car)}
    reports = []
    for path in paths:  # one bag at a time, so that each report counts its own dropped states
        dropped = {topic: stream.non_finite for topic, stream in streams.items()}
        _, (report,) = read_messages([path], [ev_topic, ov_topic], reader,
                                     lambda topic, message, recorded_at: streams[topic].add(message, recorded_at))
        for topic, stream in streams.items():
            if stream.wrong_type is not None:
                raise BagError("bag %s: %s holds %s messages, not kmdkl_racing/VehicleState"
                               % (path, topic, stream.wrong_type))
            if stream.non_finite > dropped[topic]:
                report.warnings.append("bag %s: dropped %d state(s) with NaN or infinite values on %s"
                                       % (path, stream.non_finite - dropped[topic], topic))
        for text in report.warnings:
            LOG.warning(text)
        reports.append(report)
    ov = streams[ov_topic]
    if ov_car and ov_car not in ov.cars:
        raise BagError("%s holds no state of car %r (it has %s)" % (ov_topic, ov_car, _car_list(ov.cars)))
    if not ov_car and len(ov.cars) > 1:
        raise BagError("%s holds the states of several cars (%s): choose the OV with --ov-car"
                       % (ov_topic, _car_list(ov.cars)))
    return streams[ev_topic], ov, reports


def _car_list(cars: Dict[str, int]) -> str:
    return ", ".join("%s: %d" % (car or "(no car id)", count) for car, count in sorted(cars.items())) or "none"


@dataclass
class PredictionStream:
    """The `kmdkl_racing/TrajectoryPrediction` messages of one topic (a predictor's output), as
    arrays named like the race log's `pred_*`. Messages recorded before the calibration fields
    existed read as not recalibrated (scale 1, OOD score -1), those before the one-sigma scale
    with one-sigma scale 1, those before the model id with an empty `pred_model_id`; messages
    whose per-step fields disagree in length, or with a horizon other than the first message's,
    are counted, not used."""

    stamps: List[float] = field(default_factory=list)
    rows: Dict[str, list] = field(default_factory=dict)
    dropped: int = 0
    wrong_type: Optional[str] = None  # the type of a message on the topic that is no TrajectoryPrediction
    car: str = ""  # only the predictions of this car ("": every one; one recorded before car ids is kept)
    cars: Dict[str, int] = field(default_factory=dict)  # car id -> predictions read on the topic

    def add(self, message) -> None:
        car_id = str(getattr(message, "car_id", ""))  # empty: one opponent, or recorded before the field
        self.cars[car_id] = self.cars.get(car_id, 0) + 1
        if self.car and car_id and car_id != self.car:
            return
        try:
            n = len(message.x)
            scale = np.asarray(getattr(message, "covariance_scale", ()), dtype=float)
            one_sigma = np.asarray(getattr(message, "one_sigma_scale", ()), dtype=float)
            cov = np.asarray(message.xy_covariance, dtype=float)
        except (AttributeError, TypeError, ValueError):  # a topic of another type (read_prediction_stream says so)
            self.wrong_type = message_type(message)
            return
        horizon = len(self.rows["pred_xy_mean"][0]) if self.stamps else n
        if (n == 0 or n != horizon or len(message.y) != n or cov.size != 4 * n or scale.size not in (0, n)
                or one_sigma.size not in (0, n)):
            self.dropped += 1
            return
        calibrated = scale.size == n
        values = dict(pred_xy_mean=np.column_stack([message.x, message.y]).astype(float),
                      pred_xy_cov=cov.reshape(n, 2, 2), pred_psi=np.asarray(message.psi, dtype=float),
                      pred_covariance_scale=scale if calibrated else np.ones(n),
                      pred_one_sigma_scale=one_sigma if one_sigma.size == n else np.ones(n),
                      pred_ood_score=float(getattr(message, "ood_score", -1.0)),
                      pred_ood_flag=bool(getattr(message, "out_of_distribution", False)),
                      pred_fallback="->" in message.predictor, pred_time=float(message.computation_time),
                      pred_dt=float(message.dt),
                      pred_calibration=(getattr(message, "calibration", "") or "none") if calibrated else "none",
                      pred_model_id=str(getattr(message, "model_id", "") or ""))
        self.stamps.append(stamp_seconds(message.header.stamp))
        for key, value in values.items():
            self.rows.setdefault(key, []).append(value)

    def arrays(self) -> Dict[str, np.ndarray]:
        """pred_t and the rows in stamp order (empty arrays when there were none)."""
        order = np.argsort(self.stamps, kind="stable")
        out = {"pred_t": np.asarray(self.stamps, dtype=float)[order]}
        for key, values in self.rows.items():
            out[key] = np.asarray(values)[order]
        return out


def read_prediction_stream(paths: Sequence[str], topic: str, reader: str = "auto", car: str = ""):
    """The predictions recorded on `topic` in the bags (`PredictionStream`), with a report per bag;
    `car`: only those of that OV (the EV of a race of several OVs predicts each on its one topic);
    without it a topic with the predictions of several cars is refused."""
    stream = PredictionStream(car=car)
    reports = []
    for path in paths:
        dropped = stream.dropped
        _, (report,) = read_messages([path], [topic], reader, lambda _, message, __: stream.add(message))
        if stream.wrong_type is not None:
            raise BagError("bag %s: %s holds %s messages, not kmdkl_racing/TrajectoryPrediction"
                           % (path, topic, stream.wrong_type))
        if stream.dropped > dropped:
            report.warnings.append("bag %s: dropped %d prediction(s) on %s whose steps do not agree"
                                   % (path, stream.dropped - dropped, topic))
        for text in report.warnings:
            LOG.warning(text)
        reports.append(report)
    named = {name for name in stream.cars if name}
    if not car and len(named) > 1:
        raise BagError("%s holds the predictions of several cars (%s): choose the OV with --ov-car"
                       % (topic, _car_list(stream.cars)))
    return stream, reports


def split_at_resets(ev: StateStream, ov: StateStream, source: str,
                    tolerance: float = RESET_TOLERANCE) -> Tuple[List[Tuple[StateStream, StateStream]], List[str]]:
    """One bag's streams cut where either's stamps go back (a restarted clock): the (EV, OV) pairs
    of each recording in recording order, and the warnings that say so."""
    cuts = sorted(set(ev.resets(tolerance) + ov.resets(tolerance)))
    if not cuts:
        return [(ev, ov)], []
    edges = [-np.inf] + cuts + [np.inf]
    parts = [(ev.between(a, b), ov.between(a, b)) for a, b in zip(edges[:-1], edges[1:])]
    warning = ("%s: the stamps go back %d time(s) (a restarted simulator or clock?): read as %d separate "
               "recordings" % (source, len(cuts), len(parts)))
    LOG.warning(warning)
    return parts, [warning]


def _segments(grid: np.ndarray, stamps_list, max_gap: float) -> List[np.ndarray]:
    """Runs of grid points at which every stream has messages at most max_gap apart around them."""
    usable = np.ones(grid.size, bool)
    for stamps in stamps_list:
        last = stamps.size - 1
        following = np.clip(np.searchsorted(stamps, grid, side="left"), 0, last)
        preceding = np.clip(np.searchsorted(stamps, grid, side="right") - 1, 0, last)
        usable &= (grid >= stamps[0]) & (grid <= stamps[-1]) & (stamps[following] - stamps[preceding] <= max_gap)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], usable.astype(int), [0]])))
    return [np.arange(start, stop) for start, stop in zip(edges[::2], edges[1::2])]


def _resample(track: Track, grid, stamps, states, laps):
    columns = []
    for i in range(states.shape[1]):
        values = np.unwrap(states[:, i]) if i == 2 else states[:, i]
        columns.append(np.interp(grid, stamps, values))
    resampled = np.column_stack(columns)
    resampled[:, 2] = wrap_angle(resampled[:, 2])
    s, e_lat, e_psi = track.to_frenet(resampled[:, 0], resampled[:, 1], resampled[:, 2])
    frenet = np.column_stack([s, e_lat, e_psi, resampled[:, 3]])
    lap_index = np.clip(np.searchsorted(stamps, grid, side="right") - 1, 0, len(laps) - 1)
    return resampled, frenet, laps[lap_index]


def streams_to_races(track: Track, ev: StateStream, ov: StateStream, dt: float, max_gap: float,
                     min_duration: float, source: str) -> List[RaceRecord]:
    """Resample both streams on a common dt grid and cut it into races at dropouts."""
    ev_t, ev_x, ev_lap = ev.arrays()
    ov_t, ov_x, ov_lap = ov.arrays()
    if ev_t.size < 2 or ov_t.size < 2:
        raise BagError("%s: need state messages of both cars; got %d EV and %d OV messages"
                       % (source, ev_t.size, ov_t.size))
    start, stop = max(ev_t[0], ov_t[0]), min(ev_t[-1], ov_t[-1])
    grid = start + dt * np.arange(int(np.floor((stop - start) / dt + 1e-9)) + 1)
    races = []
    for index in _segments(grid, [ev_t, ov_t], max_gap):
        times = grid[index]
        if times[-1] - times[0] < min_duration:
            continue
        ev_state, ev_frenet, ev_laps = _resample(track, times, ev_t, ev_x, ev_lap)
        ov_state, ov_frenet, ov_laps = _resample(track, times, ov_t, ov_x, ov_lap)
        arrays = dict(t=times - times[0], ev_state=ev_state, ov_state=ov_state, ev_frenet=ev_frenet,
                      ov_frenet=ov_frenet, ev_lap=ev_laps, ov_lap=ov_laps)
        races.append(RaceRecord(arrays, {"source": source, "start_stamp": float(times[0])}))
    return races
