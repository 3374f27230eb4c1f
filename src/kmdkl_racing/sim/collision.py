"""Contact between two cars' footprints: detection (separating axis test) and response.

A footprint is the car's oriented rectangle (length along the heading, width across it)
centred on the centre of gravity. `footprint_contact` returns the penetration depth, the
contact normal and a contact point; `resolve_contact` applies an impulse with restitution
at that point (changing both cars' body velocities and yaw rates) and then moves the cars
apart along the normal so that they no longer overlap. The contact has no friction: the
impulse acts along the normal only.
"""
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from ..vehicle import VehicleParams

TOUCH_TOLERANCE = 1e-9  # m: footprints closer than this count as touching, i.e. in contact


@dataclass(frozen=True)
class Contact:
    """An overlap of footprints A and B.

    depth: penetration depth (m, >= 0; 0 when the footprints just touch);
    normal: unit vector (2,) from A towards B along which the overlap is smallest;
    point: (2,) map-frame point where the impulse acts (the mean of the corners of each
        footprint inside the other, or the midpoint of the centres when no corner is inside);
    normal_speed: approach speed of B relative to A along the normal at the point (m/s,
        positive while the footprints move into each other).
    """

    depth: float
    normal: np.ndarray
    point: np.ndarray
    normal_speed: float


def footprint_axes(psi: float) -> Tuple[np.ndarray, np.ndarray]:
    """Unit vectors along and across a car with heading psi."""
    along = np.array([np.cos(psi), np.sin(psi)])
    return along, np.array([-along[1], along[0]])


def footprint_corners(state, length: float, width: float) -> np.ndarray:
    """(4, 2) corners of the footprint of a car in state [x, y, psi, ...], counter-clockwise."""
    along, across = footprint_axes(state[2])
    centre = np.asarray(state[:2], dtype=float)
    half_l, half_w = length / 2.0, width / 2.0
    signs = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    return centre + signs[:, :1] * half_l * along + signs[:, 1:] * half_w * across


def _inside(points: np.ndarray, state, length: float, width: float) -> np.ndarray:
    along, across = footprint_axes(state[2])
    relative = points - np.asarray(state[:2], dtype=float)
    return ((np.abs(relative @ along) <= length / 2.0 + TOUCH_TOLERANCE)
            & (np.abs(relative @ across) <= width / 2.0 + TOUCH_TOLERANCE))


def point_velocity(state, point) -> np.ndarray:
    """Map-frame velocity of a point rigidly attached to a car in state [x, y, psi, v_lon, v_lat, w_z]."""
    along, across = footprint_axes(state[2])
    lever = np.asarray(point, dtype=float) - np.asarray(state[:2], dtype=float)
    return state[3] * along + state[4] * across + state[5] * np.array([-lever[1], lever[0]])


def footprint_contact(state_a, state_b, length: float, width: float) -> Optional[Contact]:
    """The contact between two equal footprints, or None when they are apart."""
    state_a = np.asarray(state_a, dtype=float)
    state_b = np.asarray(state_b, dtype=float)
    offset = state_b[:2] - state_a[:2]
    if np.hypot(*offset) > np.hypot(length, width) + TOUCH_TOLERANCE:
        return None
    corners_a = footprint_corners(state_a, length, width)
    corners_b = footprint_corners(state_b, length, width)
    depth, normal = np.inf, None
    for axis in footprint_axes(state_a[2]) + footprint_axes(state_b[2]):
        projected_a, projected_b = corners_a @ axis, corners_b @ axis
        overlap = min(projected_a.max(), projected_b.max()) - max(projected_a.min(), projected_b.min())
        if overlap < -TOUCH_TOLERANCE:
            return None
        if overlap < depth:
            depth, normal = overlap, axis
    if normal @ offset < 0.0:
        normal = -normal
    inside = np.concatenate([corners_b[_inside(corners_b, state_a, length, width)],
                             corners_a[_inside(corners_a, state_b, length, width)]])
    point = inside.mean(axis=0) if len(inside) else (state_a[:2] + state_b[:2]) / 2.0
    normal_speed = float((point_velocity(state_a, point) - point_velocity(state_b, point)) @ normal)
    return Contact(max(float(depth), 0.0), normal, point, normal_speed)


def resolve_contact(state_a, state_b, contact: Contact, params: VehicleParams,
                    restitution: float) -> Tuple[np.ndarray, np.ndarray]:
    """New states of A and B after the contact impulse and the positional correction.

    The impulse j along the normal makes the relative normal speed at the contact point
    -restitution times its approach value (rigid bodies of mass m and yaw inertia Iz); a
    pair already separating gets no impulse. Both cars are then moved apart by half the
    depth each (equal masses), so their footprints touch but no longer overlap.
    """
    new_a = np.array(state_a, dtype=float)
    new_b = np.array(state_b, dtype=float)
    normal = contact.normal
    lever_a = contact.point - new_a[:2]
    lever_b = contact.point - new_b[:2]
    arm_a = lever_a[0] * normal[1] - lever_a[1] * normal[0]
    arm_b = lever_b[0] * normal[1] - lever_b[1] * normal[0]
    if contact.normal_speed > 0.0:
        inverse_mass = 2.0 / params.mass + (arm_a ** 2 + arm_b ** 2) / params.yaw_inertia
        impulse = (1.0 + restitution) * contact.normal_speed / inverse_mass
        for state, sign, arm in ((new_a, -1.0, arm_a), (new_b, 1.0, arm_b)):
            along, across = footprint_axes(state[2])
            velocity = state[3] * along + state[4] * across + sign * impulse / params.mass * normal
            state[3], state[4] = velocity @ along, velocity @ across
            state[5] += sign * impulse * arm / params.yaw_inertia
    new_a[:2] -= contact.depth / 2.0 * normal
    new_b[:2] += contact.depth / 2.0 * normal
    return new_a, new_b
