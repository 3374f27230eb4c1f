"""Overtake detection: the EV goes from behind to ahead of the OV and stays ahead for `hold` s."""
from typing import List, Optional


class OvertakeDetector:
    """Feed it the EV's lead over the OV (unwrapped progress s_ev - s_ov, m) at increasing times.

    A crossing from lead <= 0 to lead > 0 is an overtake once the lead has stayed positive
    for `hold` seconds; it is dated at the crossing. Falling back before then cancels it, and
    the EV can overtake again after being re-passed. A race that ends during the hold leaves
    the crossing unconfirmed (`pending`).
    """

    def __init__(self, hold: float = 1.0):
        self.hold = float(hold)
        self.overtakes: List[float] = []
        self.pending: Optional[float] = None
        self._was_ahead: Optional[bool] = None

    def update(self, time: float, lead: float) -> Optional[float]:
        """Record one sample; returns the crossing time of an overtake confirmed by it, else None."""
        ahead = bool(lead > 0.0)
        if not ahead:
            self.pending = None
        elif self._was_ahead is False:
            self.pending = time
        self._was_ahead = ahead
        if self.pending is not None and time - self.pending >= self.hold - 1e-9:
            confirmed, self.pending = self.pending, None
            self.overtakes.append(confirmed)
            return confirmed
        return None
