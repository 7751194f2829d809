"""Statistics of a study over seeds: the mean and the 95 % confidence interval of the mean
(Student t with n - 1 degrees of freedom), and paired reductions.

For samples x_1..x_n (one per seed), the interval is mean +- t_{0.975, n-1} s / sqrt(n) with
s the sample standard deviation (ddof = 1); with n < 2 it is undefined (NaN). The samples
are independent: seed i draws new wave phases and new sensor noise for every run.

A reduction of a candidate against a baseline is paired by seed (both runs of seed i share
the same sea and noise): r_i = 100 (1 - c_i / b_i) in %, positive when the candidate's
value is smaller; the interval is that of the r_i.

A rate (the loss-of-control rate of a controller in a case: k runs of n) is given with the
Wilson score interval (E. B. Wilson, "Probable inference, the law of succession, and
statistical inference", JASA 22, 1927): with p = k / n and z the standard normal quantile,

    centre = (p + z^2 / 2n) / (1 + z^2 / n),
    half   = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / 4n^2),

which stays inside [0, 1] and is not empty at k = 0 or k = n (where the normal
approximation p +- z sqrt(p (1 - p) / n) collapses to a point), the common case here: a
controller that never loses control in M = 30 seeds has a rate in [0, 11.4 %].
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Optional, Sequence

import numpy as np
from scipy import stats

CONFIDENCE = 0.95


@dataclass(frozen=True)
class Estimate:
    """Mean of n samples with the half-width of its confidence interval."""

    n: int
    mean: float
    half: float          # NaN when n < 2
    std: float           # NaN when n < 2
    low: float           # smallest sample
    high: float          # largest sample

    def as_dict(self) -> Dict[str, Optional[float]]:
        return {k: _clean(getattr(self, k)) for k in ("n", "mean", "half", "std", "low", "high")}

    def contains(self, value: float) -> bool:
        return math.isfinite(self.half) and abs(value - self.mean) <= self.half


NAN_ESTIMATE = Estimate(0, math.nan, math.nan, math.nan, math.nan, math.nan)


def t_quantile(n: int, confidence: float = CONFIDENCE) -> float:
    """Two-sided Student t quantile for n samples (n - 1 degrees of freedom)."""
    if n < 2:
        return math.nan
    return float(stats.t.ppf(0.5 + confidence / 2.0, n - 1))


def estimate(samples: Sequence[float], confidence: float = CONFIDENCE) -> Estimate:
    """Mean and confidence half-width of the finite ``samples`` (non-finite ones dropped)."""
    x = np.asarray([v for v in samples if v is not None and math.isfinite(v)], dtype=float)
    n = len(x)
    if n == 0:
        return NAN_ESTIMATE
    mean = float(x.mean())
    if n < 2:
        return Estimate(1, mean, math.nan, math.nan, mean, mean)
    std = float(x.std(ddof=1))
    return Estimate(n, mean, t_quantile(n, confidence) * std / math.sqrt(n), std, float(x.min()), float(x.max()))


def reductions(candidate: Dict[int, float], baseline: Dict[int, float]) -> Dict[int, float]:
    """Paired reductions 100 (1 - c_i / b_i) (%) for the seeds both have with b_i != 0."""
    out = {}
    for seed, c in candidate.items():
        b = baseline.get(seed)
        if b is None or c is None or not math.isfinite(b) or not math.isfinite(c) or b == 0.0:
            continue
        out[seed] = 100.0 * (1.0 - c / b)
    return out


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


@dataclass(frozen=True)
class Rate:
    """k events in n trials with the Wilson score interval [low, high]."""

    k: int
    n: int
    rate: float          # k / n (NaN when n = 0)
    low: float
    high: float

    def as_dict(self) -> Dict[str, Optional[float]]:
        return {k: _clean(getattr(self, k)) for k in ("k", "n", "rate", "low", "high")}


def wilson(k: int, n: int, confidence: float = CONFIDENCE) -> Rate:
    """The rate k / n with its Wilson score interval (module docstring)."""
    if isinstance(k, bool) or isinstance(n, bool) or not isinstance(k, int) or not isinstance(n, int) \
            or n < 0 or not 0 <= k <= max(n, 0):
        raise ValueError(f"wilson(k, n) needs integers 0 <= k <= n, got k={k!r}, n={n!r}")
    if n == 0:
        return Rate(0, 0, math.nan, math.nan, math.nan)
    z = float(stats.norm.ppf(0.5 + confidence / 2.0))
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n))
    # Exactly 0 and 1 at the ends (rounding would put them a hair outside).
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return Rate(k, n, p, low, high)
