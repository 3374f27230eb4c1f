"""MPCC (eq. 1 of the paper) for the ego car and the opponent policies: CasADi + Ipopt."""
from .config import MPCCConfig
from .controller import MPCCController, MPCCResult

__all__ = ["MPCCConfig", "MPCCController", "MPCCResult"]
