"""Spectral estimators of the buoy record: regular components (a_n, omega_n, eps_n) from
J samples zeta_M(j), j = 0..J-1, taken every dt from t_start (Section "Disturbance Preview
Predictor").

Both return the components in the phase convention of ``WaveComponents``
(zeta(0, t) = sum a_n cos(omega_n t - eps_n), absolute time t), restricted to the band
[f_min, f_max]:

* ``fft_components``, the paper's estimator: F_n = sum_j zeta_M(j) exp(-i 2 pi j n / J),
  omega_n = 2 pi n / (J dt). The paper's A_n = |F_n| and eps_n = angle F_n are written here
  with their normalisation and sign made explicit: a record a cos(omega_n tau + psi),
  tau = j dt, has F_n = (J a / 2) e^{i psi}, so

      a_n = 2 |F_n| / J,        eps_n = omega_n t_start - angle F_n

  (DC and the Nyquist bin are never components). The FFT treats the record as one period of
  a periodic signal; the jump between its two ends leaks into every bin and is propagated
  with each bin's speed, which leaves an error floor of order 10 % of std(zeta) on a sea
  whose frequencies are not multiples of 1 / (J dt).
* ``LeastSquares``: the record is fitted by a sum of cos/sin pairs on a frequency grid
  ``oversampling`` times finer than the FFT's, df = 1 / (oversampling J dt), over the band,
  minimising sum_j (zeta_M(j) - model(tau_j))^2 + lambda (J/2) |x|^2 (a light ridge; the
  pairs of a grid finer than 1 / (J dt) are not orthogonal on the record). The fitted sum
  is not forced to be periodic, so it needs no energy to bridge the jump at the record's
  ends. The normal equations have a matrix G = A^T A that depends only on (J, dt, grid)
  (local time tau = t - t_start is the same for every record), so it is factorised once;
  A^T zeta is a zero-padded FFT (length oversampling J) read at the grid bins, so one fit
  costs one FFT and two triangular solves. With the full band and oversampling = 1 it
  reduces to the FFT estimate (the bins are orthogonal) up to the ridge.

  A grid finer than 1 / (J dt) is redundant on a record of length J dt (about half of G's
  eigenvalues are tiny: sinusoids closer than 1 / T_M are hard to tell apart over T_M), so
  the ridge chooses among nearly equivalent fits the one of least energy, which spreads a
  component over neighbouring frequencies. That is the right prior for a sea with a
  continuous spectrum (the fit is then 2-3 times more accurate than the FFT) but not for
  a line spectrum on the FFT bins, which the FFT reproduces exactly and this fit within
  ~1 % of Hs. The ridge trades bias for noise: on the report's W1 sea
  (``benchmarks/dswp_report.py``) a ridge of 1e-7 is no more accurate than 1e-3 without
  noise (0.028 against 0.029 std(zeta) now; on a purely linear sea it halves the error),
  but with 5 cm of buoy noise it amplifies the noise tenfold (0.36) where 1e-3 gives 0.036.

A taper (Hann, Tukey) is no remedy here: it weights down the newest samples, the ones the
prediction at the vehicle depends on most (``benchmarks/dswp_report.py`` measures it).
"""
from __future__ import annotations

import numpy as np
from scipy import linalg

from .. import checks, limits


def _band(f_min: float, f_max: float) -> tuple[float, float]:
    lo = checks.positive("f_min", f_min)
    hi = checks.positive("f_max", f_max)
    if not hi > lo:
        raise ValueError(f"f_max must be > f_min, got f_min={lo!r} Hz, f_max={hi!r} Hz")
    return lo, hi


def fft_bins(n_samples: int, dt: float, f_min: float, f_max: float) -> np.ndarray:
    """Indices n of the FFT bins of an n_samples record with f_min <= n / (J dt) <= f_max,
    strictly between DC and the Nyquist frequency."""
    J = checks.integer("n_samples", n_samples, minimum=4)
    dt = checks.positive("dt", dt)
    lo, hi = _band(f_min, f_max)
    n = np.arange(J // 2 + 1)
    f = n / (J * dt)
    return n[(f >= lo - 1e-12) & (f <= hi + 1e-12) & (n > 0) & (2 * n != J)]


def fft_components(record, dt: float, t_start: float, f_min: float, f_max: float):
    """(amplitude [m], omega [rad/s], phase [rad]) of the FFT bins with f_min <= f <= f_max."""
    y = checks.finite("record", record)
    if y.ndim != 1 or y.size < 4:
        raise ValueError(f"record must be a 1-D array of at least 4 samples, got shape {y.shape}")
    J = y.size
    n = fft_bins(J, dt, f_min, f_max)
    F = np.fft.rfft(y)[n]
    omega = 2.0 * np.pi * n / (J * dt)
    return 2.0 * np.abs(F) / J, omega, omega * t_start - np.angle(F)


class LeastSquares:
    """Least-squares fit of components to records of ``n_samples`` samples every ``dt``
    (module docstring). The factorisation is built once, in the constructor."""

    def __init__(self, n_samples: int, dt: float, f_min: float, f_max: float,
                 oversampling: int = 2, ridge: float = 1e-3):
        self.n_samples = checks.integer("n_samples", n_samples, minimum=4)
        self.dt = checks.positive("dt", dt)
        lo, hi = _band(f_min, f_max)
        self.oversampling = checks.integer("oversampling", oversampling, minimum=1, maximum=limits.OVERSAMPLING)
        self.ridge = checks.non_negative("ridge", ridge)
        J, o = self.n_samples, self.oversampling
        df = 1.0 / (o * J * self.dt)
        m = np.arange(int(np.ceil(lo / df - 1e-9)), int(np.floor(hi / df + 1e-9)) + 1)
        m = m[(m > 0) & (2 * m < o * J)]  # strictly between DC and the Nyquist frequency
        if m.size == 0:
            raise ValueError(f"the band [{lo!r}, {hi!r}] Hz holds no frequency of the grid "
                             f"df = {df!r} Hz below the Nyquist frequency {0.5 / self.dt!r} Hz")
        if J * 2 * m.size > limits.LS_ELEMENTS:     # the design matrix A below, before it is made
            raise ValueError(f"the least-squares fit of {m.size} frequencies to {J} samples needs a "
                             f"{J} x {2 * m.size} matrix, more than {limits.LS_ELEMENTS} elements "
                             f"(components/limits.py): shorten the record, narrow the band or lower oversampling")
        self.bins = m
        self.omega = 2.0 * np.pi * m * df
        self.omega.setflags(write=False)
        tau = np.arange(J) * self.dt
        phase = np.outer(tau, self.omega)
        A = np.hstack([np.cos(phase), np.sin(phase)])
        G = A.T @ A
        G[np.diag_indices_from(G)] += self.ridge * 0.5 * J
        try:
            self._factor = linalg.cho_factor(G, lower=False, check_finite=False)
            (self._potrs,) = linalg.get_lapack_funcs(("potrs",), (self._factor[0], G))
        except linalg.LinAlgError:
            raise ValueError(f"the least-squares fit is singular for ridge={ridge!r}; use a "
                             f"ridge > 0 or oversampling 1") from None

    def components(self, record, t_start: float):
        """(amplitude [m], omega [rad/s], phase [rad]) fitted to ``record``."""
        y = np.asarray(record, dtype=float)
        if y.shape != (self.n_samples,):
            raise ValueError(f"record must have shape ({self.n_samples},), got {y.shape}")
        R = np.fft.rfft(y, n=self.oversampling * self.n_samples)[self.bins]
        rhs = np.concatenate([R.real, -R.imag])      # A^T y: sum y cos, sum y sin
        # linalg.cho_solve's own LAPACK call (potrs), without its per-call wrapper
        x, info = self._potrs(self._factor[0], rhs, lower=False)
        if info != 0:   # pragma: no cover - the factor is valid by construction
            raise ValueError(f"the least-squares solve failed (LAPACK potrs info {info})")
        c, s = x[:self.omega.size], x[self.omega.size:]
        # c cos(w tau) + s sin(w tau) = a cos(w tau - phi), tau = t - t_start
        return np.hypot(c, s), self.omega.copy(), self.omega * t_start + np.arctan2(s, c)
