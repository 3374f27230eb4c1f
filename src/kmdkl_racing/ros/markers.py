"""rviz markers for the track, predicted ellipses, plans and car footprints."""
import math
from typing import Sequence, Tuple

import numpy as np
from geometry_msgs.msg import Point, Quaternion
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..metrics import covariance_ellipse
from ..trajectory import TrajectoryDistribution
from ..track import Track

Color = Tuple[float, float, float, float]
TRACK_COLOR: Color = (0.1, 0.1, 0.1, 1.0)
CENTRELINE_COLOR: Color = (0.6, 0.6, 0.6, 1.0)


def yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _marker(kind: int, namespace: str, marker_id: int, frame_id: str, stamp, color: Color) -> Marker:
    marker = Marker(type=kind, ns=namespace, id=marker_id, action=Marker.ADD)
    marker.header.frame_id = frame_id
    marker.header.stamp = stamp
    marker.color = ColorRGBA(*color)
    marker.pose.orientation.w = 1.0
    return marker


def _polyline(points: np.ndarray, namespace: str, marker_id: int, frame_id: str, stamp, color: Color,
              width: float) -> Marker:
    marker = _marker(Marker.LINE_STRIP, namespace, marker_id, frame_id, stamp, color)
    marker.scale.x = width
    marker.points = [Point(float(x), float(y), 0.0) for x, y in points]
    return marker


def track_markers(track: Track, frame_id: str, stamp) -> MarkerArray:
    """Centreline and both edges as line strips (published latched once)."""
    lines = track.boundaries()
    markers = [_polyline(lines["left"], "track", 0, frame_id, stamp, TRACK_COLOR, 0.03),
               _polyline(lines["right"], "track", 1, frame_id, stamp, TRACK_COLOR, 0.03),
               _polyline(lines["center"], "track", 2, frame_id, stamp, CENTRELINE_COLOR, 0.01)]
    return MarkerArray(markers=markers)


def prediction_markers(prediction: TrajectoryDistribution, frame_id: str, stamp, namespace: str,
                       color: Color, sigmas: Sequence[float] = (1.0, 2.0), min_diameter: float = 0.01) -> MarkerArray:
    """The mean path and flat k-sigma ellipses of each step; DELETEALL first so old steps vanish."""
    markers = [delete_all_marker(frame_id, namespace),
               _polyline(prediction.xy_mean, namespace, 0, frame_id, stamp, color, 0.02)]
    marker_id = 1
    for k_index, k in enumerate(sigmas):
        alpha = color[3] * (0.45 if k_index == 0 else 0.2)
        for step in range(prediction.horizon):
            major, minor, angle = covariance_ellipse(prediction.xy_cov[step], k)
            ellipse = _marker(Marker.CYLINDER, namespace, marker_id, frame_id, stamp, color[:3] + (alpha,))
            ellipse.pose.position = Point(float(prediction.xy_mean[step, 0]), float(prediction.xy_mean[step, 1]), 0.0)
            ellipse.pose.orientation = yaw_quaternion(angle)
            ellipse.scale.x = max(major, min_diameter)
            ellipse.scale.y = max(minor, min_diameter)
            ellipse.scale.z = 0.005
            markers.append(ellipse)
            marker_id += 1
    return MarkerArray(markers=markers)


def delete_all_marker(frame_id: str, namespace: str) -> Marker:
    """The marker that clears a display (rviz clears all its markers, whatever their namespace)."""
    clear = Marker(action=Marker.DELETEALL, ns=namespace)
    clear.header.frame_id = frame_id
    return clear


def combined_markers(clear: Marker, arrays: Sequence[MarkerArray]) -> MarkerArray:
    """Several `prediction_markers` arrays (one per car, each in a namespace of its own) as one
    array on one topic: `clear` first, then their markers without their own DELETEALL, which would
    clear the cars before them."""
    markers = [clear]
    for array in arrays:
        markers.extend(marker for marker in array.markers if marker.action != Marker.DELETEALL)
    return MarkerArray(markers=markers)


def car_marker(state: Sequence[float], length: float, width: float, frame_id: str, stamp, namespace: str,
               color: Color) -> Marker:
    """The car's footprint as a flat box at its pose."""
    box = _marker(Marker.CUBE, namespace, 0, frame_id, stamp, color)
    box.pose.position = Point(float(state[0]), float(state[1]), 0.05)
    box.pose.orientation = yaw_quaternion(float(state[2]))
    box.scale.x, box.scale.y, box.scale.z = length, width, 0.1
    return box


def text_marker(text: str, x: float, y: float, frame_id: str, stamp, namespace: str, height: float = 0.6,
                size: float = 0.12, color: Color = (0.0, 0.0, 0.0, 1.0)) -> Marker:
    """A text that faces the viewer, `height` m above (x, y)."""
    marker = _marker(Marker.TEXT_VIEW_FACING, namespace, 0, frame_id, stamp, color)
    marker.pose.position = Point(float(x), float(y), float(height))
    marker.scale.z = size
    marker.text = text
    return marker
