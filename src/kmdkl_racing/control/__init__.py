"""MPCC (eq. 1 of the paper) for the ego car and the opponent policies: CasADi + Ipopt.

An opponent policy is one MPCC YAML file, found by name or path in `policies`.

A room: may import the base modules (track, vehicle, trajectory for the predicted opponent)
and `sim`'s types, never `estimation` or `prediction`.
"""
from .config import MPCCConfig
from .controller import SOLVER_OUTCOMES, MPCCController, MPCCResult

__all__ = ["MPCCConfig", "MPCCController", "MPCCResult", "SOLVER_OUTCOMES"]
