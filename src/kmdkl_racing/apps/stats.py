"""Intervals and paired comparisons of the experiment's numbers.

Every number of a table is a ratio over races (or common logs): sum(numerators) / sum(denominators)
-- a mean of per-race values has denominators 1, a pooled MSE the squared errors over the window
counts. Its interval is a percentile bootstrap over races: the races are resampled with
replacement within each stratum (the OV policy, so every resample keeps the design's balance),
`resamples` times, and the ratio recomputed; the interval is the central `confidence` part of
those.

A paired comparison takes two entries on the same units (same policy and seed, or the same
common log) and one statistic, the difference of their ratios of sums
D = sum(num_a) / sum(den_a) - sum(num_b) / sum(den_b). Its interval: D on the same bootstrap
resamples of the units. Its p-value: a sign-flip permutation test of the same D on the same
units (`SignFlip`): under "no difference" a unit's two entries are exchangeable, so each unit's
a and b are swapped at random (numerator and denominator together), D recomputed, and
p = (1 + #{|D*| >= |D|}) / (1 + R) over R random swaps (two-sided; 1 when a and b are equal). A
swap never moves a unit out of its stratum, so the test keeps the design's strata as the
bootstrap does. Test and interval being on one statistic, they agree but near the edge, where the
percentile interval and the permutation test (two procedures) may fall on either side of
1 - confidence; the report shows both and says so there.

R = `PERMUTATIONS` = 9999: the smallest p is 1e-4, so Holm's correction (`holm`) over a family of
m comparisons can still reach 0.05 for m up to 499 (the largest family of the default protocol,
one open-loop table, has 55).

A rate that never happened has the interval [0, 0] (the bootstrap cannot see beyond its sample):
with n races, an event that never happened still may have a rate up to about 3/n.
"""
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence

import numpy as np

#: random swaps of the sign-flip test (R); see the module docstring for why this many
PERMUTATIONS = 9999
#: results.json `statistics` records of the method (files without them: Wilcoxon, uncorrected)
PAIRED_TEST = "sign-flip permutation of the units, the same difference of ratios of sums as the interval"
CORRECTION = "holm"


@dataclass(frozen=True)
class Bootstrap:
    confidence: float = 0.95
    resamples: int = 2000
    seed: int = 0

    def indices(self, strata: Sequence) -> np.ndarray:
        """(resamples, n) indices into the units, resampled within each stratum."""
        strata = np.asarray(list(strata))
        rng = np.random.default_rng(self.seed)
        out = np.empty((self.resamples, len(strata)), dtype=int)
        for value in sorted(set(strata.tolist()), key=str):
            members = np.flatnonzero(strata == value)
            out[:, members] = members[rng.integers(0, len(members), size=(self.resamples, len(members)))]
        return out

    def bounds(self, samples: np.ndarray):
        samples = samples[np.isfinite(samples)]
        if samples.size == 0:
            return float("nan"), float("nan")
        tail = 100.0 * (1.0 - self.confidence) / 2.0
        low, high = np.percentile(samples, [tail, 100.0 - tail])
        return float(low), float(high)


@dataclass(frozen=True)
class SignFlip:
    """The paired test's random swaps: `permutations` (R) draws, seeded, so a results.json is
    reproduced exactly."""

    permutations: int = PERMUTATIONS
    seed: int = 0
    chunk: int = 2000  # swaps drawn and evaluated at a time (bounded memory with many units)

    def p_value(self, num_a, num_b, den_a, den_b) -> float:
        """(1 + #{|D*| >= |D|}) / (1 + R) of D = sum(num_a)/sum(den_a) - sum(num_b)/sum(den_b),
        each unit's (num, den) of a and b swapped with probability 1/2 in every draw. Every
        denominator must be positive (`paired` keeps only such units)."""
        arrays = [np.asarray(v, dtype=float) for v in (num_a, num_b, den_a, den_b)]
        stacked = np.stack(arrays)  # (4, n): num_a, num_b, den_a, den_b
        observed = _difference(stacked.sum(axis=1))
        # rounding of the sums is not a difference: |D*| within it of |D| counts as reached
        tolerance = 1e-10 * (abs(stacked[0].sum() / stacked[2].sum()) + abs(stacked[1].sum() / stacked[3].sum()))
        rng = np.random.default_rng(self.seed)
        reached, left = 0, self.permutations
        while left > 0:
            count = min(self.chunk, left)
            swap = rng.integers(0, 2, size=(count, stacked.shape[1])).astype(float)
            keep = 1.0 - swap
            # per draw the four sums: a's entries where kept plus b's where swapped, and so on
            sums = np.stack([keep @ stacked[0] + swap @ stacked[1], keep @ stacked[1] + swap @ stacked[0],
                             keep @ stacked[2] + swap @ stacked[3], keep @ stacked[3] + swap @ stacked[2]])
            reached += int(np.sum(np.abs(_difference(sums)) >= abs(observed) - tolerance))
            left -= count
        return (1.0 + reached) / (1.0 + self.permutations)


def _difference(sums: np.ndarray):
    """D from the sums (num_a, num_b, den_a, den_b) along the first axis."""
    return sums[0] / sums[2] - sums[1] / sums[3]


def _ratio(numerators: np.ndarray, denominators: np.ndarray, index: Optional[np.ndarray] = None):
    if index is None:
        num, den = numerators.sum(), denominators.sum()
        return num / den if den > 0 else float("nan")
    num, den = numerators[index].sum(axis=-1), denominators[index].sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def _clean(numerators, denominators, strata):
    numerators = np.asarray(numerators, dtype=float)
    denominators = np.ones_like(numerators) if denominators is None else np.asarray(denominators, dtype=float)
    keep = np.isfinite(numerators) & np.isfinite(denominators)
    strata = np.asarray(list(strata) if strata is not None else [0] * len(numerators), dtype=object)
    return numerators[keep], denominators[keep], strata[keep]


def interval(numerators, denominators=None, strata=None, bootstrap: Bootstrap = Bootstrap()) -> Dict[str, float]:
    """The ratio sum(num) / sum(den) over the units with a value and its bootstrap interval:
    {"value", "low", "high", "n"} (n: the units; NaN where there is none)."""
    num, den, strata = _clean(numerators, denominators, strata)
    if num.size == 0 or den.sum() <= 0:
        return {"value": float("nan"), "low": float("nan"), "high": float("nan"), "n": int(num.size)}
    samples = _ratio(num, den, bootstrap.indices(strata))
    low, high = bootstrap.bounds(samples)
    return {"value": float(_ratio(num, den)), "low": low, "high": high, "n": int(num.size)}


def paired(num_a, num_b, den_a=None, den_b=None, strata=None, bootstrap: Bootstrap = Bootstrap(),
           sign_flip: SignFlip = SignFlip()) -> Dict[str, float]:
    """Entry A against entry B on the same units (index i is one unit for both): the difference of
    their ratios of sums (A - B), its paired bootstrap interval and the sign-flip p-value of that
    same difference. Units where either has no value are left out.
    {"difference", "low", "high", "p", "n"}."""
    num_a, num_b = np.asarray(num_a, dtype=float), np.asarray(num_b, dtype=float)
    den_a = np.ones_like(num_a) if den_a is None else np.asarray(den_a, dtype=float)
    den_b = np.ones_like(num_b) if den_b is None else np.asarray(den_b, dtype=float)
    strata = np.asarray(list(strata) if strata is not None else [0] * len(num_a), dtype=object)
    keep = (np.isfinite(num_a) & np.isfinite(num_b) & np.isfinite(den_a) & np.isfinite(den_b)
            & (den_a > 0) & (den_b > 0))
    num_a, num_b, den_a, den_b, strata = num_a[keep], num_b[keep], den_a[keep], den_b[keep], strata[keep]
    if num_a.size == 0:
        return {"difference": float("nan"), "low": float("nan"), "high": float("nan"), "p": float("nan"), "n": 0}
    index = bootstrap.indices(strata)
    samples = _ratio(num_a, den_a, index) - _ratio(num_b, den_b, index)
    low, high = bootstrap.bounds(samples)
    return {"difference": float(_ratio(num_a, den_a) - _ratio(num_b, den_b)), "low": low, "high": high,
            "p": sign_flip.p_value(num_a, num_b, den_a, den_b), "n": int(num_a.size)}


def holm(p_values: Sequence[float]) -> List[float]:
    """Holm's step-down adjusted p-values of one family (in the given order): the i-th smallest of
    m is max over j <= i of min(1, (m - j + 1) p_(j)). It keeps the chance of any false "shown"
    in the family at alpha. NaN (no pairs) stays NaN and is not counted in m."""
    values = np.asarray(list(p_values), dtype=float)
    out = np.full(values.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(values))
    order = finite[np.argsort(values[finite], kind="stable")]
    m = len(order)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * values[i]))
        out[i] = running
    return [float(v) for v in out]


def median_interval(groups: Sequence[np.ndarray], strata=None, bootstrap: Bootstrap = Bootstrap()) -> Dict[str, float]:
    """The median of the pooled values of the units (one array per unit) and its bootstrap interval
    over units."""
    groups = [np.asarray(g, dtype=float) for g in groups]
    strata = np.asarray(list(strata) if strata is not None else [0] * len(groups), dtype=object)
    keep = [i for i, g in enumerate(groups) if g.size]
    if not keep:
        return {"value": float("nan"), "low": float("nan"), "high": float("nan"), "n": 0}
    groups, strata = [groups[i] for i in keep], strata[keep]
    everything = np.concatenate(groups)
    samples = np.array([np.median(np.concatenate([groups[i] for i in row]))
                        for row in bootstrap.indices(strata)[: min(bootstrap.resamples, 1000)]])
    low, high = bootstrap.bounds(samples)
    return {"value": float(np.median(everything)), "low": low, "high": high, "n": len(groups)}
