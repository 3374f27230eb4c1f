"""The one vehicle model: dynamic bicycle with Pacejka tyres, RK4, used by every component.

State X = [x, y, psi, v_lon, v_lat, w_z] (map-frame position of the centre of gravity,
heading, body-frame velocities, yaw rate); input u = [F_xx, delta] (rear longitudinal tyre
force in N, front steering angle in rad). The continuous dynamics are defined once,
symbolically in CasADi; the MPCC embeds the symbolic RK4 step and the simulator and the
predictors call the same CasADi functions numerically.

Low speed: slip angles are undefined at standstill and the tyre model becomes infinitely
stiff as v_lon -> 0, so within `blend_speed +- blend_width` the velocity dynamics blend
(C1 smoothstep in v_lon) into a kinematic bicycle model whose v_lat and w_z relax to their
kinematic values with time constant `kinematic_time_constant`. Below the band the model is
purely kinematic (a parked car stays parked whatever the steering), above it purely
dynamic. The slip-angle denominator is floored at SLIP_SPEED_FLOOR so values and
derivatives stay finite at v_lon = 0.
"""
from dataclasses import asdict, dataclass
from typing import Optional

import casadi as ca
import numpy as np

from .config_files import check_positive_fields, dataclass_from_dict, load_yaml
from .paths import config_path

STATE_NAMES = ("x", "y", "psi", "v_lon", "v_lat", "w_z")
INPUT_NAMES = ("force", "steering")
NX = len(STATE_NAMES)
NU = len(INPUT_NAMES)
SLIP_SPEED_FLOOR = 0.05  # m/s, regularises atan(v / v_lon) at standstill


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of one car; the numbers live in config/vehicle.yaml (BARC)."""

    mass: float
    yaw_inertia: float
    lf: float
    lr: float
    friction: float
    pacejka_b: float
    pacejka_c: float
    gravity: float
    length: float
    width: float
    max_steering: float
    max_force: float
    blend_speed: float
    blend_width: float
    kinematic_time_constant: float

    @property
    def wheelbase(self) -> float:
        return self.lf + self.lr

    @property
    def tyre_peak_force(self) -> float:
        """Pacejka D per axle: mu m g / 2 (equal axle loads)."""
        return self.friction * self.mass * self.gravity / 2.0

    @classmethod
    def from_dict(cls, data: dict, where: str = "vehicle parameters") -> "VehicleParams":
        """Every field required and a finite positive number (the model divides by most of them)."""
        params = dataclass_from_dict(cls, data, where, required=True)
        check_positive_fields(params, where)
        return params

    @classmethod
    def from_yaml(cls, path=None) -> "VehicleParams":
        path = path or config_path("vehicle.yaml")
        return cls.from_dict(load_yaml(path, "vehicle parameters"), "vehicle parameters %s" % path)

    def to_dict(self) -> dict:
        return asdict(self)


def continuous_dynamics(state, control, params: VehicleParams):
    """dX/dt of the blended dynamic/kinematic bicycle model (CasADi expressions)."""
    _, _, psi, v_lon, v_lat, w_z = (state[i] for i in range(NX))
    force, delta = control[0], control[1]
    p = params
    v_slip = ca.sqrt(v_lon ** 2 + SLIP_SPEED_FLOOR ** 2)
    alpha_front = delta - ca.atan((v_lat + p.lf * w_z) / v_slip)
    alpha_rear = -ca.atan((v_lat - p.lr * w_z) / v_slip)
    peak = p.tyre_peak_force
    lateral_front = peak * ca.sin(p.pacejka_c * ca.atan(p.pacejka_b * alpha_front))
    lateral_rear = peak * ca.sin(p.pacejka_c * ca.atan(p.pacejka_b * alpha_rear))

    dyn_v_lon = (force - lateral_front * ca.sin(delta)) / p.mass + v_lat * w_z
    dyn_v_lat = (lateral_rear + lateral_front * ca.cos(delta)) / p.mass - v_lon * w_z
    dyn_w_z = (lateral_front * p.lf * ca.cos(delta) - lateral_rear * p.lr) / p.yaw_inertia

    tan_delta = ca.tan(delta)
    kin_v_lon = force / p.mass
    kin_v_lat = (v_lon * tan_delta * p.lr / p.wheelbase - v_lat) / p.kinematic_time_constant
    kin_w_z = (v_lon * tan_delta / p.wheelbase - w_z) / p.kinematic_time_constant

    ramp = ca.fmin(ca.fmax((v_lon - p.blend_speed + p.blend_width) / (2.0 * p.blend_width), 0.0), 1.0)
    weight = ramp * ramp * (3.0 - 2.0 * ramp)
    return ca.vertcat(
        v_lon * ca.cos(psi) - v_lat * ca.sin(psi),
        v_lon * ca.sin(psi) + v_lat * ca.cos(psi),
        w_z,
        weight * dyn_v_lon + (1.0 - weight) * kin_v_lon,
        weight * dyn_v_lat + (1.0 - weight) * kin_v_lat,
        weight * dyn_w_z + (1.0 - weight) * kin_w_z,
    )


def rk4_step(ode, state, control, dt: float, substeps: int):
    """`substeps` classic RK4 steps of length dt/substeps (works on CasADi and numbers)."""
    h = dt / substeps
    x = state
    for _ in range(substeps):
        k1 = ode(x, control)
        k2 = ode(x + h / 2.0 * k1, control)
        k3 = ode(x + h / 2.0 * k2, control)
        k4 = ode(x + h * k3, control)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


class VehicleModel:
    """Discrete-time model X_{k+1} = f(X_k, u_k) for one step `dt` split into `substeps`.

    `discrete` is a CasADi Function usable symbolically (MPCC) or numerically; `step` and
    `step_batch` are the numeric fast paths for the simulator and the predictor rollouts.
    """

    def __init__(self, params: Optional[VehicleParams] = None, dt: float = 0.1, substeps: int = 4):
        if dt <= 0.0 or substeps < 1:
            raise ValueError("dt must be positive and substeps >= 1 (got %r, %r)" % (dt, substeps))
        self.params = params or VehicleParams.from_yaml()
        self.dt = float(dt)
        self.substeps = int(substeps)
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        self.ode = ca.Function("vehicle_ode", [x, u], [continuous_dynamics(x, u, self.params)],
                               ["x", "u"], ["dxdt"])
        self.discrete = ca.Function("vehicle_rk4", [x, u], [rk4_step(self.ode, x, u, self.dt, self.substeps)],
                                    ["x", "u"], ["x_next"])
        self._batched = {}

    def step(self, state, control) -> np.ndarray:
        """One numeric step of one car: state (6,), control (2,) -> next state (6,)."""
        return np.asarray(self.discrete(state, control)).reshape(NX)

    def step_batch(self, states, controls) -> np.ndarray:
        """One numeric step of many cars at once: (n, 6), (n, 2) -> (n, 6)."""
        states = np.asarray(states, dtype=float)
        controls = np.broadcast_to(np.asarray(controls, dtype=float), (states.shape[0], NU))
        n = states.shape[0]
        if n not in self._batched:
            self._batched[n] = self.discrete.map(n)
        return np.asarray(self._batched[n](states.T, controls.T)).T

    def clip_control(self, control) -> np.ndarray:
        """Saturate a command to the actuator limits."""
        p = self.params
        control = np.asarray(control, dtype=float)
        return np.array([np.clip(control[0], -p.max_force, p.max_force),
                         np.clip(control[1], -p.max_steering, p.max_steering)])
