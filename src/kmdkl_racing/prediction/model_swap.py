"""Changing the model of a running predictor without stopping it (a hot swap): the new model
directory is loaded and checked in a background thread while the old model goes on predicting,
and the predictor's own thread installs it between two predictions.

    swapper = ModelSwapper(lambda directory: load_candidate(directory, track, "kmdkl", options))
    swapper.request("/data/models/kmdkl_heat1")     # returns at once
    ...
    candidate = swapper.poll()                      # on the prediction thread, every period
    if candidate is not None:
        guard = candidate.guard                     # the next prediction is the new model's

`load_candidate` builds the predictor of the directory (its kind must be the running one's, its
horizon and step too) and runs the **self-check**: one prediction on the **probe window**, the
validation window stored in its model.json at training (`cards.PROBE_KEY`), or for a model
without one `default_probe` (both cars on the centreline, the OV 1 m ahead, at 1.5 m/s). The
prediction must be finite everywhere (means, covariances) with covariances that are positive
semi-definite; a stored probe's step-N mean must also lie within `PROBE_TOLERANCE_M` of the one
recorded at training (a model.pt and model.json that load but do not compute what was trained).
The predictor is reset after the check, so the probe leaves nothing in its calibration.

A load or a check that fails leaves the old model in place: `status()` says which directory
failed and why (a node reports it as a WARN diagnostic). One request runs at a time; a request
while one is loading is refused (False). Nothing here imports ROS: predictor_node is a thin user.
"""
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from ..errors import InputError
from ..track import Track
from .base import InteractionHistory
from .cards import PROBE_KEY, model_id

#: m, a stored probe's step-N mean (x, y) may move by this much from the one recorded at training
#: (the samples are seeded: across machines the means agree to ~1e-6 m)
PROBE_TOLERANCE_M = 0.05
#: m/s and m of the default probe: both cars on the centreline, the OV this far ahead
DEFAULT_PROBE_SPEED, DEFAULT_PROBE_GAP = 1.5, 1.0


def default_probe(track: Track, history: int, horizon: int, dt: float) -> InteractionHistory:
    """A plain window any model can predict on: both cars on the centreline at
    `DEFAULT_PROBE_SPEED`, the OV `DEFAULT_PROBE_GAP` ahead, the EV planning to hold its speed."""
    steps = np.arange(-(history - 1), horizon + 1) * dt * DEFAULT_PROBE_SPEED
    ov_s = track.wrap(2.0 + DEFAULT_PROBE_GAP + steps)
    ev_s = track.wrap(2.0 + steps)

    def frenet(s):
        return np.column_stack([s, np.zeros_like(s), np.zeros_like(s), np.full_like(s, DEFAULT_PROBE_SPEED)])

    ov, ev = frenet(ov_s), frenet(ev_s)
    x, y, psi = track.to_cartesian(ov[history - 1:history, 0], ov[history - 1:history, 1],
                                   ov[history - 1:history, 2])
    ov_state = np.array([x[0], y[0], psi[0], DEFAULT_PROBE_SPEED, 0.0, 0.0])
    return InteractionHistory(0.0, ev[:history], ov[:history], ov_state, ev_plan=ev[history:])


def stored_probe(metadata: dict, history: int, horizon: int):
    """(InteractionHistory, expected step-N mean (x, y)) of model.json's probe, None when it has
    none or one that does not fit the predictor (a shorter history than it needs, another horizon)."""
    probe = metadata.get(PROBE_KEY)
    if not isinstance(probe, dict):
        return None
    try:
        ev, ov = np.asarray(probe["ev_frenet"], float), np.asarray(probe["ov_frenet"], float)
        state, plan = np.asarray(probe["ov_state"], float), np.asarray(probe["ev_plan"], float)
        expected = np.asarray(probe["expected_last_xy"], float)
    except (KeyError, TypeError, ValueError):
        return None
    if ev.ndim != 2 or ev.shape[1:] != (4,) or ov.shape != ev.shape or len(ov) < history or state.shape != (6,) \
            or plan.shape != (horizon, 4) or expected.shape != (2,):
        return None
    return InteractionHistory(0.0, ev, ov, state, ev_plan=plan), expected


def self_check(predictor, history: InteractionHistory, expected_last_xy=None) -> Optional[str]:
    """Why `predictor` fails the self-check on `history` (see the module docstring), None when it passes."""
    predictor.reset()
    try:
        distribution = predictor.predict(history)
    except Exception as error:  # any failure of a new model is a reason to keep the old one
        return "the probe prediction raised %s: %s" % (type(error).__name__, " ".join(str(error).split())[:160])
    finally:
        predictor.reset()
    for name in ("frenet_mean", "frenet_cov", "xy_mean", "xy_cov"):
        values = np.asarray(getattr(distribution, name), dtype=float)
        if not np.all(np.isfinite(values)):
            return "the probe prediction's %s is not finite (%d of %d values)" % (
                name, int(np.sum(~np.isfinite(values))), values.size)
    if distribution.horizon != predictor.horizon:
        return "the probe prediction has %d steps, not %d" % (distribution.horizon, predictor.horizon)
    smallest = float(np.min(np.linalg.eigvalsh(np.asarray(distribution.xy_cov, dtype=float))))
    if smallest < -1e-9:
        return "the probe prediction's covariance is not positive semi-definite (eigenvalue %.3g)" % smallest
    if expected_last_xy is not None:
        moved = float(np.linalg.norm(np.asarray(distribution.xy_mean[-1]) - np.asarray(expected_last_xy)))
        if moved > PROBE_TOLERANCE_M:
            return ("the probe's step-%d mean is %.3f m from the one recorded at training (more than %.2f m)"
                    % (predictor.horizon, moved, PROBE_TOLERANCE_M))
    return None


@dataclass
class SwapCandidate:
    """A loaded model that passed its self-check, ready to replace the running one."""

    guard: object            # online.GuardedPredictor
    model_dir: str
    model_id: str
    probe: str               # "stored" or "default"
    load_seconds: float


def load_candidate(directory, track: Track, kind: str, options: Optional[dict] = None,
                   horizon: Optional[int] = None, dt: Optional[float] = None) -> SwapCandidate:
    """The guard of the model in `directory`, loaded and self-checked; an InputError (naming the
    directory) when it cannot serve in place of the running `kind` predictor of `horizon` steps
    of `dt` s, or fails its self-check."""
    from .online import GuardedPredictor
    from .registry import create_predictor
    from .storage import read_metadata

    started = time.perf_counter()
    metadata = read_metadata(directory)
    if metadata["kind"] != kind:
        raise InputError("%s holds a %s model; the node predicts with %s (switch the predictor first)"
                         % (directory, metadata["kind"], kind))
    predictor = create_predictor(kind, track, dict(options or {}, model_dir=str(directory)))
    if horizon is not None and predictor.horizon != horizon or dt is not None and abs(predictor.dt - dt) > 1e-9:
        raise InputError("%s predicts %d steps of %.3f s, the running predictor %s steps of %s s"
                         % (directory, predictor.horizon, predictor.dt, horizon, dt))
    length = max(predictor.history_length, 1)
    stored = stored_probe(metadata, length, predictor.horizon)
    if stored is None:
        history, expected, probe = default_probe(track, length, predictor.horizon, predictor.dt), None, "default"
    else:
        (history, expected), probe = stored, "stored"
    reason = self_check(predictor, history, expected)
    if reason is not None:
        raise InputError("%s failed its self-check on the %s probe window: %s" % (directory, probe, reason))
    guard = GuardedPredictor(predictor, track)
    return SwapCandidate(guard, str(directory), model_id(metadata), probe, time.perf_counter() - started)


class ModelSwapper:
    """Background loads of model directories for a running predictor (see the module docstring).

    `load(directory)` returns a `SwapCandidate` or raises; any exception is a failed swap with its
    message as the reason. `clock` is for the status's times (monotonic seconds)."""

    def __init__(self, load: Callable[[str], SwapCandidate], clock: Callable[[], float] = time.monotonic):
        self._load = load
        self._clock = clock
        self._lock = threading.Lock()
        self._thread: Optional[threading.Thread] = None
        self._ready: Optional[SwapCandidate] = None
        self._status = {"state": "idle", "model_dir": None, "reason": None, "requested_at": None,
                        "finished_at": None, "swapped_at": None, "load_seconds": None, "model_id": None,
                        "failures": 0, "swaps": 0}

    def request(self, directory) -> bool:
        """Start loading `directory` in the background; False (and nothing started) while another
        request is loading or waiting to be installed."""
        directory = str(directory)
        with self._lock:
            if self._status["state"] in ("loading", "ready"):
                return False
            self._status.update(state="loading", model_dir=directory, reason=None, requested_at=self._clock(),
                                finished_at=None, swapped_at=None, load_seconds=None, model_id=None)
            self._thread = threading.Thread(target=self._run, args=(directory,), name="model-swap", daemon=True)
            self._thread.start()
        return True

    def _run(self, directory: str) -> None:
        try:
            candidate = self._load(directory)
        except Exception as error:  # anything that goes wrong keeps the old model, with the reason
            reason = " ".join(str(error).split()) or type(error).__name__
            with self._lock:
                self._status.update(state="failed", reason=reason, finished_at=self._clock())
                self._status["failures"] += 1
            return
        with self._lock:
            self._ready = candidate
            self._status.update(state="ready", finished_at=self._clock(), load_seconds=candidate.load_seconds,
                                model_id=candidate.model_id)

    def poll(self, accept: Optional[Callable[[SwapCandidate], Optional[str]]] = None) -> Optional[SwapCandidate]:
        """The candidate that passed its check, once, to be installed now; else None. `accept`
        (the caller's last word: why it cannot install it now, None if it can) turns a candidate
        into a failed swap with that reason (the predictor was switched while it loaded)."""
        with self._lock:
            candidate, self._ready = self._ready, None
        if candidate is None:
            return None
        reason = accept(candidate) if accept is not None else None
        with self._lock:
            if reason is not None:
                self._status.update(state="failed", reason=reason, finished_at=self._clock())
                self._status["failures"] += 1
                return None
            self._status.update(state="swapped", swapped_at=self._clock())
            self._status["swaps"] += 1
        return candidate

    def busy(self) -> bool:
        with self._lock:
            return self._status["state"] in ("loading", "ready")

    def wait(self, timeout: float) -> bool:
        """Wait for the loading thread (tests, tools); True when it has finished."""
        thread = self._thread
        if thread is not None:
            thread.join(timeout)
            return not thread.is_alive()
        return True

    def status(self) -> dict:
        """A copy of the swap's state: `state` idle | loading | ready | swapped | failed, the
        `model_dir` asked for, the failure's `reason`, the times (the swapper's clock), the new
        `model_id`, and the counts of swaps and failures so far."""
        with self._lock:
            return dict(self._status)


def resolve_model_dir(directory: str, base: Optional[Path] = None) -> str:
    """`directory` made absolute (relative to `base`, default the working directory)."""
    path = Path(directory).expanduser()
    if not path.is_absolute():
        path = (base or Path.cwd()) / path
    return str(path)


class PredictorModels:
    """What a predictor node keeps of its models for hot swaps (`predictor_node`'s `model_dir`):
    the model directory in use per predictor name, the `ModelSwapper`, and the lines its log
    and diagnostics show. ROS-free; the node calls `request` from its reconfigure callback,
    `poll` at the start of every prediction period and reads `warning` / `diagnostics`."""

    def __init__(self, track: Track, model_dirs: Optional[dict] = None, clock: Callable[[], float] = time.monotonic,
                 load: Callable = load_candidate):
        self.track = track
        self.model_dirs = {name: resolve_model_dir(directory) for name, directory in (model_dirs or {}).items()
                           if directory}
        self._load = load
        self._request = None  # (kind, options, horizon, dt) of the pending request
        self.swapper = ModelSwapper(self._load_requested, clock)

    def model_dir(self, predictor: str) -> str:
        """The model directory predictor `predictor` uses ("": config/predictor.yaml's)."""
        return self.model_dirs.get(predictor, "")

    def wants(self, predictor: str, model_dir: str) -> bool:
        """Whether a `model_dir` setting asks for a swap: not empty, not the one in use, none loading."""
        model_dir = (model_dir or "").strip()
        return bool(model_dir) and resolve_model_dir(model_dir) != self.model_dir(predictor) and not self.swapper.busy()

    def _load_requested(self, directory: str) -> SwapCandidate:
        kind, options, horizon, dt = self._request
        return self._load(directory, self.track, kind, options, horizon, dt)

    def request(self, model_dir: str, guard, calibration: str = "") -> str:
        """Start loading `model_dir` for the running `guard` (an `online.GuardedPredictor`), with
        the node's calibration mode; returns the line to log."""
        directory = resolve_model_dir(model_dir.strip())
        self._request = (guard.name, {"calibration": calibration} if calibration else {},
                         guard.predictor.horizon, guard.predictor.dt)
        if not self.swapper.request(directory):
            return "a model is loading already (%s): %s not requested" % (self.swapper.status()["model_dir"],
                                                                          directory)
        return "loading the %s model %s in the background; %s keeps predicting" % (
            guard.name, directory, guard.model_id or guard.name)

    def poll(self, guard) -> Optional[SwapCandidate]:
        """The checked candidate to install now in place of `guard`, once; None otherwise (also when
        the predictor was switched to another kind while it loaded: a failed swap)."""
        def accept(candidate: SwapCandidate) -> Optional[str]:
            if candidate.guard.name != guard.name:
                return "the predictor was switched to %s while the %s model loaded" % (guard.name,
                                                                                      candidate.guard.name)
            return None

        candidate = self.swapper.poll(accept)
        if candidate is not None:
            self.model_dirs[candidate.guard.name] = candidate.model_dir
        return candidate

    def swapped_line(self, candidate: SwapCandidate) -> str:
        status = self.swapper.status()
        return "swapped to the model %s (%s, %s probe): %.2f s after the request" % (
            candidate.model_id, candidate.model_dir, candidate.probe, status["swapped_at"] - status["requested_at"])

    def warning(self, guard) -> Optional[str]:
        """The WARN summary while the last swap request failed (until the next request), else None."""
        status = self.swapper.status()
        if status["state"] != "failed":
            return None
        return "model swap to %s failed (%s): keeping %s" % (status["model_dir"], status["reason"],
                                                              guard.model_id or guard.name)

    def diagnostics(self, guard) -> list:
        """(key, value) pairs of the node's diagnostics."""
        status = self.swapper.status()
        state = status["state"]
        if state == "idle":
            swap = "none requested"
        elif state == "failed":
            swap = "failed: %s (%s)" % (status["model_dir"], status["reason"])
        elif state == "swapped":
            swap = "swapped to %s (%s) %.2f s after the request" % (
                status["model_id"], status["model_dir"], status["swapped_at"] - status["requested_at"])
        else:
            swap = "%s %s" % (state, status["model_dir"])
        return [("model id", guard.model_id or "none"),
                ("model dir", self.model_dir(guard.name) or "config/predictor.yaml's"),
                ("model swap", swap), ("model swaps", "%d done, %d failed" % (status["swaps"], status["failures"]))]
