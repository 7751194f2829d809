"""Linear dispersion relation of surface gravity waves on water of depth d.

    omega^2 = g k tanh(k d)                       (paper, below eq. `WaveEquation`)

``wavenumber`` solves it exactly (Newton iteration in y = k d from Eckart's explicit
approximation, to machine precision); ``depth=math.inf`` gives the deep-water branch
k = omega^2 / g, which the DSWP predictor of the paper uses (k_n = omega_n^2 / g).
``phase_velocity`` c = omega / k and ``group_velocity`` c_g = c/2 (1 + 2kd / sinh 2kd)
fix the predictable window of the predictor (eq. `dswp_time_period`).
``shallow_water_frequency`` is the lowest frequency the finite-depth sea supports: below it
(k d < pi / 10, d / L < 1/20) the waves are shallow-water waves.

All functions are vectorised over ``omega`` (any shape) and take one scalar depth.
"""
from __future__ import annotations

import math

import numpy as np

from .. import checks
from ..parameters import GRAVITY

_MAX_NEWTON = 60
# The boundary of shallow water, d / L = 1/20 (k d = pi / 10): below it the waves are no longer
# described by the sea of eqs. `WaveEquation`, `ParticleVelocityX/Z` (the second-order terms,
# ~ 1 / sinh^4 kd, grow without bound; the waves there are cnoidal, not Stokes waves).
SHALLOW_WATER_KD = math.pi / 10.0


def _omega(omega) -> np.ndarray:
    w = checks.finite("omega", omega)
    if not np.all(w > 0.0):
        bad = w[~(w > 0.0)].ravel()[0]
        raise ValueError(f"omega must be > 0 rad/s, got {float(bad)!r}")
    return w


def _depth(depth) -> float:
    """A water depth > 0; math.inf is allowed and means deep water."""
    try:
        d = float(depth)
    except (TypeError, ValueError):
        raise ValueError(f"depth must be a number > 0 (or inf), got {depth!r}") from None
    if math.isnan(d) or not d > 0.0:
        raise ValueError(f"depth must be > 0 m (or inf for deep water), got {depth!r}")
    return d


def deep_water_wavenumber(omega, g: float = GRAVITY) -> np.ndarray:
    """k = omega^2 / g, the kd -> infinity limit of the dispersion relation."""
    w = _omega(omega)
    return w * w / checks.positive("g", g)


def wavenumber(omega, depth, g: float = GRAVITY) -> np.ndarray:
    """Wavenumber k [1/m] solving omega^2 = g k tanh(k d) for each omega > 0 [rad/s].

    ``depth`` [m] > 0, or ``math.inf`` for deep water. The relative residual
    |omega^2 - g k tanh(kd)| / omega^2 is at machine precision (< 1e-13 in practice).
    """
    w = _omega(omega)
    d = _depth(depth)
    g = checks.positive("g", g)
    if math.isinf(d):
        return w * w / g
    alpha = w * w * d / g  # = y tanh(y) with y = k d
    # Eckart (1952): y0 = alpha / sqrt(tanh alpha), within 5 % everywhere, so Newton on
    # f(y) = y tanh y - alpha (convex, increasing) converges in a few steps.
    y = alpha / np.sqrt(np.tanh(alpha))
    for _ in range(_MAX_NEWTON):
        t = np.tanh(y)
        f = y * t - alpha
        step = f / (t + y * (1.0 - t * t))
        y = y - step
        if np.all(np.abs(step) <= 1e-14 * y):
            break
    return y / d


def phase_velocity(omega, depth, g: float = GRAVITY) -> np.ndarray:
    """Wave celerity c = omega / k [m/s] (c in eqs. `ParticleVelocityX/Z`)."""
    w = _omega(omega)
    return w / wavenumber(w, depth, g)


def group_velocity(omega, depth, g: float = GRAVITY) -> np.ndarray:
    """Group velocity c_g = c/2 (1 + 2kd / sinh 2kd) [m/s]; c/2 in deep water."""
    w = _omega(omega)
    d = _depth(depth)
    k = wavenumber(w, d, g)
    c = w / k
    if math.isinf(d):
        return 0.5 * c
    y = k * d
    # 2y / sinh 2y written as 4y e^{-2y} / (1 - e^{-4y}): no overflow for large kd and
    # no cancellation for small kd.
    ratio = 4.0 * y * np.exp(-2.0 * y) / -np.expm1(-4.0 * y)
    return 0.5 * c * (1.0 + ratio)


def shallow_water_frequency(depth, g: float = GRAVITY) -> float:
    """The lowest frequency [Hz] of a finite-depth sea on water of ``depth`` [m]: that of
    k d = ``SHALLOW_WATER_KD`` (0.021 Hz at 54 m); 0 for deep water (``math.inf``)."""
    d = _depth(depth)
    g = checks.positive("g", g)
    if math.isinf(d):
        return 0.0
    k = SHALLOW_WATER_KD / d
    return math.sqrt(g * k * math.tanh(SHALLOW_WATER_KD)) / (2.0 * math.pi)
