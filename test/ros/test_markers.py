"""rviz marker builders: ellipse axes from covariances, marker counts, track lines."""
import math

import numpy as np
import pytest

pytest.importorskip("visualization_msgs", reason="ROS messages come with the set-up of `make test`")
import rospy  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from kmdkl_racing.prediction.base import distribution_with_fixed_circle  # noqa: E402
from kmdkl_racing.ros.markers import (combined_markers, covariance_ellipse, delete_all_marker,  # noqa: E402
                                     prediction_markers, track_markers)


def test_ellipse_axes_are_k_standard_deviations():
    rotation = np.array([[math.cos(0.3), -math.sin(0.3)], [math.sin(0.3), math.cos(0.3)]])
    cov = rotation @ np.diag([0.09, 0.01]) @ rotation.T  # sigma 0.3 along 0.3 rad, 0.1 across
    major, minor, angle = covariance_ellipse(cov, 2.0)
    assert major == pytest.approx(4 * 0.3) and minor == pytest.approx(4 * 0.1)
    assert math.cos(2 * (angle - 0.3)) == pytest.approx(1.0)  # the axis direction, either sign


def test_prediction_markers_have_a_path_and_two_ellipses_per_step(track):
    mean = np.column_stack([np.linspace(1, 2, 12), np.zeros(12), np.zeros(12), np.ones(12)])
    prediction = distribution_with_fixed_circle(track, "cav", 0.0, 0.1, mean, sigma=0.1)
    markers = prediction_markers(prediction, "map", rospy.Time(0), "prediction", (0, 0, 1, 1)).markers
    assert markers[0].action == Marker.DELETEALL
    ellipses = [m for m in markers if m.type == Marker.CYLINDER]
    assert len(ellipses) == 24
    assert ellipses[0].scale.x == pytest.approx(0.2) and ellipses[12].scale.x == pytest.approx(0.4)
    assert len({m.id for m in markers[1:]}) == len(markers) - 1


def test_several_cars_markers_are_one_array_cleared_once(track):
    """predictor_node's markers of several opponents: one DELETEALL (rviz clears the whole display with
    one, so a second would erase the cars before it), then every car's path and ellipses in its namespace."""
    mean = np.column_stack([np.linspace(1, 2, 12), np.zeros(12), np.zeros(12), np.ones(12)])
    prediction = distribution_with_fixed_circle(track, "cav", 0.0, 0.1, mean, sigma=0.1)
    arrays = [prediction_markers(prediction, "map", rospy.Time(0), "opponent_prediction/" + car, (0, 0, 1, 1))
              for car in ("opp", "opp2")]
    markers = combined_markers(delete_all_marker("map", "opponent_prediction"), arrays).markers
    assert [m.action for m in markers].count(Marker.DELETEALL) == 1 and markers[0].action == Marker.DELETEALL
    assert len(markers) == 1 + 2 * 25
    assert {m.ns for m in markers[1:]} == {"opponent_prediction/opp", "opponent_prediction/opp2"}
    assert len({(m.ns, m.id) for m in markers[1:]}) == 50
    assert [m.action for m in combined_markers(delete_all_marker("map", "x"), []).markers] == [Marker.DELETEALL]


def test_track_markers_follow_the_edges(track):
    left, right, center = track_markers(track, "map", rospy.Time(0)).markers
    x, y = left.points[10].x, left.points[10].y
    assert track.to_frenet(x, y, 0.0)[1] == pytest.approx(track.width / 2)
    assert len(center.points) > 100
