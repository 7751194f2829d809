"""Vehicle sensors: y = [x, depth, theta, u, w, q] + Gaussian noise (the measurement the
EKF of the paper's Section "Nonlinear Model Predictive Control with Preview" receives).

Default standard deviations (``SIGMA_DEFAULT``), typical of the sensors a BlueROV2 carries
for such a mission:

==========  =========  ========================================================================
channel     sigma      sensor and source of the figure
==========  =========  ========================================================================
x           0.10 m     USBL acoustic positioning; typical accuracy about 1 % of slant range
                       (e.g. Water Linked Underwater GPS G2: +-1 %; Sonardyne Micro-Ranger 2
                       and Evologics S2C R USBL quote 0.1-1 % of range), at the ~10 m range
                       of a support vessel above the vehicle.
depth       0.01 m     pressure depth sensor (Blue Robotics Bar30, MS5837-30BA: 0.2 mbar =
                       2 mm resolution); noise of one sample ~0.01 m with margin.
theta       0.5 deg    MEMS AHRS pitch (e.g. VectorNav VN-100, Xsens MTi-3: 0.5 deg dynamic
                       roll/pitch accuracy).
u, w        0.01 m/s   Doppler velocity log (e.g. Water Linked DVL A50, Nortek DVL1000:
                       single-ping velocity noise of the order of 1 cm/s near the seabed).
q           0.01 rad/s MEMS rate gyro including vibration (white noise of a consumer gyro is
                       ~0.003 rad/s at 10 Hz; rounded up).
==========  =========  ========================================================================

Noise is counter-based: the draw of sample k is ``np.random.default_rng([seed, k])``, so it
depends on (seed, k) only, never on the history, and restoring a component needs no RNG
state. The sensors sample every ``sample_time`` (0.1 s) from t = 0, and a measurement at a time
between two samples carries the noise of the last one (:meth:`Sensors.sample_index`): the noise
is a function of time, so a master that steps in other sizes sees the same measurement at the
same instant.
"""
from __future__ import annotations

import math

import numpy as np

from .. import checks

SIGMA_DEFAULT = np.array([0.10, 0.01, math.radians(0.5), 0.01, 0.01, 0.01])
"""Default noise standard deviations of [x, depth, theta, u, w, q] (m, m, rad, m/s, m/s, rad/s)."""


def validate_sigma(sigma, name: str = "sigma") -> np.ndarray:
    """Six finite, non-negative standard deviations (zeros allowed: a noiseless channel)."""
    sigma = checks.finite(name, sigma, shape=(6,))
    if np.any(sigma < 0.0):
        raise ValueError(f"{name} must be >= 0, got {sigma.tolist()!r}")
    return sigma


class Sensors:
    """Noisy measurement of the vehicle state, y_k = x_k + sigma * n_k, n_k ~ N(0, I)."""

    def __init__(self, sigma=None, seed: int = 0, sample_time: float = 0.1):
        self.sigma = validate_sigma(SIGMA_DEFAULT if sigma is None else sigma)
        self.seed = checks.integer("noise_seed", seed, minimum=0)
        self.sample_time = checks.positive("sample_time", sample_time)

    def sample_index(self, t: float) -> int:
        """The noise sample a measurement at time t carries: floor(t / sample_time), with a
        tolerance for the rounding of t_k = k h."""
        t = checks.finite("t", t, shape=())
        return max(0, int(math.floor(float(t) / self.sample_time + 1e-6)))

    def noise(self, k: int) -> np.ndarray:
        """The noise of step k: a function of (seed, k) only."""
        k = checks.integer("k", k, minimum=0)
        return self.sigma * np.random.default_rng([self.seed, k]).standard_normal(6)

    def measure(self, x, k: int) -> np.ndarray:
        """y_k = x_k + noise(k) for the state x = [x, depth, theta, u, w, q]."""
        x = checks.finite("x", x, shape=(6,))
        return x + self.noise(k)
