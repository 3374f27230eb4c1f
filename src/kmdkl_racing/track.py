"""Track geometry: a closed centreline of straights and circular arcs, and the Frenet frame.

The centreline is piecewise-constant curvature, so every quantity has a closed form. The
pose formula (`_segment_pose`) is written once, on arrays: it builds the segments and
evaluates every segment at once in the projections (a table of the segments' constants,
broadcast against the points: no Python loop over segments, which the simulator, the
estimators and the MPCC call at every step); the MPCC's CasADi centreline is a spline
through the same geometry (`casadi_centreline`), so nothing can drift apart.
"""
import math
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import versions
from .config_files import load_yaml
from .errors import InputError

CLOSURE_POSITION_TOLERANCE = 0.01  # m
CLOSURE_HEADING_TOLERANCE = 0.01  # rad


class TrackError(InputError):
    """A track description that cannot be used, with the reason in the message."""


def wrap_angle(angle):
    """Wrap angles into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class Segment:
    """One piece of centreline: a straight (curvature 0) or an arc of constant curvature."""

    length: float
    curvature: float
    s_start: float
    x0: float
    y0: float
    heading0: float


def _segment_pose(x0, y0, heading0, curvature, ds):
    """Centreline pose `ds` metres into segments starting at (x0, y0, heading0) with `curvature`
    (arrays that broadcast: one segment or the whole table)."""
    curvature = np.asarray(curvature, dtype=float)
    straight = curvature == 0.0
    k = np.where(straight, 1.0, curvature)  # no division by zero on straights (their branch is ds, 0)
    along = np.where(straight, ds, np.sin(k * ds) / k)
    across = np.where(straight, 0.0, (1.0 - np.cos(k * ds)) / k)
    c0, s0 = np.cos(heading0), np.sin(heading0)
    return x0 + c0 * along - s0 * across, y0 + s0 * along + c0 * across, heading0 + curvature * ds


class Track:
    """A closed race track of constant width around a centreline of straights and arcs.

    All numeric methods take scalars or numpy arrays and broadcast. `s` is progress along the
    centreline, `e_lat` the signed lateral offset (positive to the left), `e_psi` the heading
    relative to the centreline tangent.
    """

    def __init__(self, name: str, width: float, segments: Sequence[Tuple[float, Optional[float]]],
                 start: Tuple[float, float, float] = (0.0, 0.0, 0.0)):
        self.name = name
        self.width = float(width)
        built: List[Segment] = []
        x, y, heading = (float(v) for v in start)
        s = 0.0
        for length, radius in segments:
            curvature = 0.0 if radius is None else 1.0 / float(radius)
            segment = Segment(float(length), curvature, s, x, y, heading)
            built.append(segment)
            x, y, heading = (float(v) for v in _segment_pose(x, y, heading, curvature, segment.length))
            s += segment.length
        self.segments: Tuple[Segment, ...] = tuple(built)
        self.length = s
        self._check_closed(start, (x, y, heading))
        self._s_starts = np.array([seg.s_start for seg in self.segments])
        self._curvatures = np.array([seg.curvature for seg in self.segments])
        self._lengths = np.array([seg.length for seg in self.segments])
        self._x0 = np.array([seg.x0 for seg in self.segments])
        self._y0 = np.array([seg.y0 for seg in self.segments])
        self._heading0 = np.array([seg.heading0 for seg in self.segments])
        self._init_projection()

    def _init_projection(self) -> None:
        """Per-segment constants of the projection of a point onto each segment (`_project`)."""
        self._is_arc = self._curvatures != 0.0
        radius = 1.0 / np.where(self._is_arc, self._curvatures, 1.0)  # signed; 1 on straights (unused there)
        self._cos0, self._sin0 = np.cos(self._heading0), np.sin(self._heading0)
        # centre of each arc: 1/k along the left normal of its start, relative to the start point
        self._centre_x, self._centre_y = -self._sin0 * radius, self._cos0 * radius
        self._start_angle = np.arctan2(-self._centre_y, -self._centre_x)
        self._turn_sign = np.sign(self._curvatures)
        self._half_sweep = np.abs(self._curvatures) * self._lengths / 2.0
        self._abs_curvature = np.abs(np.where(self._is_arc, self._curvatures, 1.0))

    def _check_closed(self, start, end) -> None:
        gap = math.hypot(end[0] - start[0], end[1] - start[1])
        turn = float(wrap_angle(end[2] - start[2]))
        if gap > CLOSURE_POSITION_TOLERANCE or abs(turn) > CLOSURE_HEADING_TOLERANCE:
            raise TrackError(
                "track '%s' does not close into a loop: the last segment ends %.4f m and %.4f rad "
                "away from the start (tolerances %.2f m, %.2f rad)"
                % (self.name, gap, turn, CLOSURE_POSITION_TOLERANCE, CLOSURE_HEADING_TOLERANCE))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_yaml(cls, path) -> "Track":
        """Load a track from the YAML schema documented in config/tracks/l_shape.yaml."""
        return cls.from_dict(load_yaml(path, "track file", TrackError), source=str(path))

    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>") -> "Track":
        """Validate a parsed track description; every problem names the field at fault."""
        if not isinstance(data, dict):
            raise TrackError("%s: a track must be a mapping with name, width and segments" % source)
        unknown = set(data) - {"name", "width", "segments", "start"}
        if unknown:
            raise TrackError("%s: unknown track field(s) %s" % (source, sorted(unknown, key=str)))
        name = str(data.get("name", "track"))
        width = _positive_number(data.get("width"), "%s: width" % source)
        raw_segments = data.get("segments")
        if not isinstance(raw_segments, list) or not raw_segments:
            raise TrackError("%s: segments must be a non-empty list" % source)
        segments = []
        for index, raw in enumerate(raw_segments):
            where = "%s: segment %d" % (source, index)
            if not isinstance(raw, dict):
                raise TrackError("%s must be a mapping like {length: 2.3} or {length: 3.14, radius: 1.0}"
                                 % where)
            unknown = set(raw) - {"length", "radius"}
            if unknown:
                raise TrackError("%s has unknown field(s) %s" % (where, sorted(unknown, key=str)))
            length = _positive_number(raw.get("length"), "%s length" % where)
            radius = raw.get("radius")
            if radius is not None:
                radius = _number(radius, "%s radius" % where)
                if radius == 0.0:
                    raise TrackError("%s radius must be non-zero (omit it for a straight)" % where)
                if abs(radius) <= width / 2.0:
                    raise TrackError("%s radius %.3f m is not larger than half the track width %.3f m"
                                     % (where, abs(radius), width / 2.0))
            segments.append((length, radius))
        start = data.get("start", {}) or {}
        if not isinstance(start, dict) or set(start) - {"x", "y", "heading"}:
            raise TrackError("%s: start must be a mapping with x, y, heading" % source)
        start_pose = tuple(_number(start.get(key, 0.0), "%s: start %s" % (source, key))
                           for key in ("x", "y", "heading"))
        try:
            return cls(name, width, segments, start_pose)
        except TrackError as error:  # the segments do not close into a loop: name the file too
            raise TrackError("%s: %s" % (source, error)) from None

    # ------------------------------------------------------------------ progress helpers
    def wrap(self, s):
        """Wrap progress into [0, length)."""
        wrapped = np.mod(s, self.length)
        return np.where(wrapped >= self.length, 0.0, wrapped)

    def gap(self, s_a, s_b):
        """s_a - s_b wrapped into [-length/2, length/2): how far a is ahead of b."""
        half = self.length / 2.0
        return np.mod(np.asarray(s_a) - np.asarray(s_b) + half, self.length) - half

    def unwrap(self, s):
        """A sequence of progress values (1-D) made continuous across the lap line, from s[0] on.

        Consecutive values are assumed less than half a lap apart."""
        s = np.asarray(s)
        return s[0] + np.concatenate([[0.0], np.cumsum(self.gap(s[1:], s[:-1]))])

    def _segment_index(self, s_wrapped):
        index = np.searchsorted(self._s_starts, s_wrapped, side="right") - 1
        return np.clip(index, 0, len(self.segments) - 1)

    def curvature(self, s):
        """Signed curvature eta(s): 1/radius on arcs (positive turning left), 0 on straights."""
        return self._curvatures[self._segment_index(self.wrap(s))]

    # ------------------------------------------------------------------ Frenet frame
    def centreline(self, s):
        """Centreline position and tangent heading at progress s: (x, y, heading)."""
        s = self.wrap(np.asarray(s, dtype=float))
        index = self._segment_index(s)
        x, y, heading = _segment_pose(self._x0[index], self._y0[index], self._heading0[index],
                                      self._curvatures[index], s - self._s_starts[index])
        return x, y, wrap_angle(heading)

    def to_cartesian(self, s, e_lat, e_psi):
        """Frenet (s, e_lat, e_psi) to Cartesian (x, y, psi)."""
        s, e_lat, e_psi = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (s, e_lat, e_psi)))
        xc, yc, heading = self.centreline(s)
        x = xc - e_lat * np.sin(heading)
        y = yc + e_lat * np.cos(heading)
        return x, y, wrap_angle(heading + e_psi)

    def to_frenet(self, x, y, psi, near_s=None):
        """Cartesian (x, y, psi) to Frenet (s, e_lat, e_psi) by projection onto the nearest segment.

        Exact inverse of `to_cartesian` for points within the track width (the width is
        smaller than twice every radius, and no two parts of the L-shape come that close).
        `near_s` (same shape, optional) keeps the projection within a quarter lap of a
        known progress, so that points far off the track (an extrapolated prediction) do
        not jump to a neighbouring part of the track.
        """
        x, y, psi = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, psi)))
        px, py = x[..., None], y[..., None]  # points x segments
        along = self._project(px, py)
        fx, fy, _ = _segment_pose(self._x0, self._y0, self._heading0, self._curvatures, along)
        distance = np.hypot(px - fx, py - fy)
        candidate_s = self._s_starts + along
        if near_s is not None:
            far = np.abs(self.gap(candidate_s, np.asarray(near_s, dtype=float)[..., None])) > self.length / 4.0
            distance = np.where(far, distance + self.length, distance)
        nearest = np.argmin(distance, axis=-1)[..., None]  # the first of equally near segments
        s = self.wrap(np.take_along_axis(candidate_s, nearest, axis=-1)[..., 0])
        xc, yc, heading = self.centreline(s)
        e_lat = -(x - xc) * np.sin(heading) + (y - yc) * np.cos(heading)
        return s, e_lat, wrap_angle(psi - heading)

    def _project(self, x, y):
        """Distance along every segment of the foot of the perpendicular from (x, y), clamped;
        (x, y) broadcast against the segment table (last axis)."""
        dx, dy = x - self._x0, y - self._y0
        straight = dx * self._cos0 + dy * self._sin0
        # the angle swept from an arc's start, centred on its midpoint so both ends clamp correctly
        angle = np.arctan2(dy - self._centre_y, dx - self._centre_x) - self._start_angle
        swept = wrap_angle(self._turn_sign * angle - self._half_sweep) + self._half_sweep
        along = np.where(self._is_arc, swept / self._abs_curvature, straight)
        return np.clip(along, 0.0, self._lengths)

    # ------------------------------------------------------------------ CasADi geometry
    def casadi_centreline(self, spacing: float = 0.025):
        """CasADi Function s -> [x, y, cos(heading), sin(heading)] of the centreline, for the MPCC.

        A cubic B-spline through `centreline` samples every `spacing` m over two laps
        (s in [-1 m, 2 L)), so it is built from the same geometry as everything else and s
        needs no wrapping inside an NLP (s_0 in [0, L) and a plan never runs a lap ahead).
        Why not the exact piecewise formula: its curvature jumps at every straight/arc joint,
        which makes contouring costs only C1 there and Newton steps cycle at a joint; the
        spline is C2 and within 0.02 mm of the exact centreline (its tangent within 1% next
        to the joints), and costs one table look-up.
        """
        import casadi

        versions.require(casadi)  # casadi 3.6 cannot evaluate this interpolant on SX symbols
        grid = np.arange(-1.0, 2.0 * self.length + spacing, spacing)
        x, y, heading = self.centreline(self.wrap(grid))
        values = np.stack([x, y, np.cos(heading), np.sin(heading)], axis=1)
        return casadi.interpolant("centreline", "bspline", [grid], values.ravel(), {"lookup_mode": ["binary"]})

    # ------------------------------------------------------------------ drawing helpers
    def boundaries(self, spacing: float = 0.02) -> Dict[str, np.ndarray]:
        """Closed polylines (n x 2) of the centreline and the left and right track edges."""
        s = np.linspace(0.0, self.length, max(int(self.length / spacing), 8) + 1)
        s[-1] = 0.0
        half = self.width / 2.0
        lines = {}
        for key, offset in (("center", 0.0), ("left", half), ("right", -half)):
            x, y, _ = self.to_cartesian(s, offset, 0.0)
            lines[key] = np.column_stack([x, y])
        return lines


def _number(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TrackError("%s must be a finite number, got %r" % (what, value))
    return float(value)


def _positive_number(value, what: str) -> float:
    number = _number(value, what)
    if number <= 0.0:
        raise TrackError("%s must be positive, got %r" % (what, value))
    return number
