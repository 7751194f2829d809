"""One-dimensional wave variance spectra S(f) [m^2/Hz] and their discretisation.

* ``buoy_spectrum(case)``: the measured buoy spectra of the paper's Table I (cases W1, W2,
  W3; package data ``components/data/buoy_spectra.csv``, 27 non-uniform bins each).
* ``jonswap(f, Hs, Tp, gamma)``: the JONSWAP spectrum scaled to a given significant height.
* ``bin_widths(f)``: the width of the frequency band each discrete frequency stands for.
* ``m0`` / ``significant_height``: zeroth moment and H_m0 = 4 sqrt(m0).

Bin widths (the one choice that fixes the energy of a synthesised sea): the band of bin i
runs between the midpoints to its neighbours, e_{i-1/2} = (f_{i-1} + f_i)/2 and
e_{i+1/2} = (f_i + f_{i+1})/2; the two outer bins are closed symmetrically about their
frequency (the first band is [f_0 - (f_1 - f_0)/2, (f_0 + f_1)/2], the last likewise), since
a tabulated value is the density of a whole bin *centred* on that frequency. So
df_0 = f_1 - f_0, df_i = (f_{i+1} - f_{i-1})/2, df_last = f_last - f_{last-1}. The
amplitudes a_i = sqrt(2 S_i df_i) of ``WaveComponents.from_spectrum`` and ``m0(...,
method="bins")`` use these same widths, so a synthesised sea carries exactly that m0. It
differs from the trapezoidal m0 over the listed bins only by half an end bin on each side
(W1-W3: 4 sqrt(m0) of 2.854/3.256/3.315 m against 2.848/3.250/3.310 m).
"""
from __future__ import annotations

import csv
import functools
import io
import math
from importlib import resources

import numpy as np
from scipy import integrate

from .. import checks

BUOY_CASES = ("W1", "W2", "W3")
# Table I of the paper: (peak period Tp [s], significant wave height Hs [m]) per case.
TABLE_I = {"W1": (7.1, 2.78), "W2": (9.5, 3.47), "W3": (11.1, 3.24)}
SPACINGS = ("uniform", "geometric", "random")
_SPACING_STREAM = 0x53504143  # "SPAC": the random frequencies' draws, apart from the phases'


def frequencies(lo: float, hi: float, n: int, spacing: str = "uniform", seed: int = 0) -> np.ndarray:
    """n frequencies over [lo, hi] Hz: "uniform" (np.linspace: a sea of them repeats itself
    after 1 / df, e.g. 201 s for 100 bins over [0.5, 4] / 7.1 s), "geometric" (a constant
    ratio, np.geomspace) or "random" (one uniform draw in each of n equal strata, from
    ``default_rng([seed, _SPACING_STREAM])``, sorted): the last two have no common period
    within a run. Each frequency stands for its own band (``bin_widths``), so the energy
    sum S_i df_i approximates m0 whatever the spacing."""
    if spacing not in SPACINGS:
        raise ValueError(f"frequency spacing must be one of {list(SPACINGS)}, got {spacing!r}")
    n = checks.integer("n", n, minimum=2)
    if not 0.0 < lo < hi:
        raise ValueError(f"the frequency range must satisfy 0 < lo < hi, got [{lo!r}, {hi!r}]")
    if spacing == "uniform":
        return np.linspace(lo, hi, n)
    if spacing == "geometric":
        return np.geomspace(lo, hi, n)
    rng = np.random.default_rng([checks.integer("seed", seed, minimum=0), _SPACING_STREAM])
    return lo + (np.arange(n) + rng.uniform(0.0, 1.0, n)) * ((hi - lo) / n)


@functools.lru_cache(maxsize=None)
def _buoy_table() -> dict:
    # The top-level package by its own name: an FMU bundles it under a build-specific one.
    package = __name__.split(".")[0]
    text = resources.files(package).joinpath("data/buoy_spectra.csv").read_text("utf-8")
    table: dict[str, tuple[list, list]] = {}
    for row in csv.DictReader(io.StringIO(text)):
        f, s = table.setdefault(row["case"], ([], []))
        f.append(float(row["frequency_hz"]))
        s.append(float(row["spectral_density_m2_per_hz"]))
    return {case: (np.array(f), np.array(s)) for case, (f, s) in table.items()}


def buoy_spectrum(case: str) -> tuple[np.ndarray, np.ndarray]:
    """Measured buoy spectrum of case "W1", "W2" or "W3": (f [Hz], S [m^2/Hz]), copies."""
    table = _buoy_table()
    if case not in table:
        raise ValueError(f"unknown sea state case {case!r}; valid cases: {sorted(table)}")
    f, s = table[case]
    return f.copy(), s.copy()


def _frequencies(f) -> np.ndarray:
    f = checks.finite("f", f)
    if f.ndim != 1 or f.size < 2:
        raise ValueError(f"f must be a 1-D array of at least 2 frequencies, got {f!r}")
    if not np.all(f > 0.0):
        raise ValueError(f"f must be > 0 Hz, got {f!r}")
    if not np.all(np.diff(f) > 0.0):
        raise ValueError(f"f must be strictly increasing, got {f!r}")
    return f


def bin_edges(f) -> np.ndarray:
    """Band edges (len(f) + 1 values): midpoints between neighbours, outer bins closed
    symmetrically about the first/last frequency (see the module docstring)."""
    f = _frequencies(f)
    mid = 0.5 * (f[1:] + f[:-1])
    return np.concatenate(([f[0] - (mid[0] - f[0])], mid, [f[-1] + (f[-1] - mid[-1])]))


def bin_widths(f) -> np.ndarray:
    """Width df_i [Hz] of the band each frequency f_i stands for (non-uniform bins)."""
    return np.diff(bin_edges(f))


def m0(f, S, method: str = "bins") -> float:
    """Zeroth spectral moment [m^2]: sum S_i df_i ("bins", the widths of ``bin_widths``,
    i.e. the variance of a sea synthesised from these bins) or the trapezoidal integral
    over the listed frequencies ("trapezoid")."""
    f = _frequencies(f)
    S = checks.finite("S", S, shape=f.shape)
    if np.any(S < 0.0):
        raise ValueError(f"S must be >= 0, got {S!r}")
    if method == "bins":
        return float(np.dot(S, bin_widths(f)))
    if method == "trapezoid":
        return float(integrate.trapezoid(S, f))
    raise ValueError(f"unknown m0 method {method!r}; valid: ['bins', 'trapezoid']")


def significant_height(f, S, method: str = "bins") -> float:
    """Spectral significant wave height H_m0 = 4 sqrt(m0) [m]."""
    return 4.0 * math.sqrt(m0(f, S, method))


def _jonswap_shape(x, gamma: float):
    """Unnormalised JONSWAP shape in x = f / f_p: x^-5 exp(-5/4 x^-4) gamma^r."""
    x = np.asarray(x, dtype=float)
    out = np.zeros_like(x)
    pos = x > 0.0
    xp = x[pos]
    sigma = np.where(xp <= 1.0, 0.07, 0.09)
    r = np.exp(-((xp - 1.0) ** 2) / (2.0 * sigma**2))
    out[pos] = xp**-5 * np.exp(-1.25 * xp**-4) * gamma**r
    return out


@functools.lru_cache(maxsize=64)
def _jonswap_norm(gamma: float) -> float:
    """Integral over x in (0, inf) of the shape, so that S integrates to Hs^2 / 16."""
    f = lambda x: float(_jonswap_shape(np.array([x]), gamma)[0])
    # Split at the peak, where the peak-enhancement factor changes its width.
    return (integrate.quad(f, 0.0, 1.0, limit=200)[0]
            + integrate.quad(f, 1.0, np.inf, limit=200)[0])


def jonswap(f, Hs, Tp, gamma=3.3) -> np.ndarray:
    """JONSWAP spectrum S(f) [m^2/Hz] with significant height Hs [m] (4 sqrt(m0) over
    0 < f < inf), peak period Tp [s] and peak-enhancement factor gamma >= 1
    (sigma = 0.07 below, 0.09 above the peak). gamma = 1 is the Pierson-Moskowitz form
    (5/16) Hs^2 f_p^4 f^-5 exp(-5/4 (f_p/f)^4)."""
    Hs = checks.positive("Hs", Hs)
    Tp = checks.positive("Tp", Tp)
    gamma = checks.positive("gamma", gamma)
    if gamma < 1.0:
        raise ValueError(f"gamma must be >= 1, got {gamma!r}")
    f = checks.finite("f", f)
    if np.any(f < 0.0):
        raise ValueError(f"f must be >= 0 Hz, got {f!r}")
    fp = 1.0 / Tp
    return Hs**2 / 16.0 / (fp * _jonswap_norm(gamma)) * _jonswap_shape(f / fp, gamma)


__all__ = ["BUOY_CASES", "TABLE_I", "SPACINGS", "frequencies", "buoy_spectrum", "jonswap", "bin_edges", "bin_widths", "m0",
           "significant_height"]
