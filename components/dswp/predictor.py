"""The Deterministic Sea Wave Prediction (DSWP) predictor as a stepped ``Component``
(paper, Section "Disturbance Preview Predictor"; eqs. `WaveEquation`, `wave_forces`,
`dswp_time_period`).

Every step the predictor appends the buoy elevation zeta_M(t_k) to a rolling record of the
last J = T_M / dt samples. Once the record is full it estimates the sea's components from
it (``estimators``: the paper's FFT, or a least-squares fit), keeps those that pass the
thresholds, propagates them to the vehicle's estimated position with the dispersion
relation (a ``WaveComponents`` sea: theta_n = k_n x - omega_n t + eps_n) and predicts, for
now and each of the next N steps t_k + j dt, j = 0..N:

* the wave load tau_E on the vehicle, by ``components.waves.loads`` (``horizon_loads``: the
  one load model, eq. `wave_forces`, the same code the true sea uses, with the same physics
  options of ``components.waves.physics``; the relative terms use the estimated velocity
  x_hat[3:], and ``dtau_dnu`` gives their Jacobian in nu, so that a model whose velocity
  departs from the estimate, the NMPC's plan, can follow them), with the pose held at the
  current estimate over the horizon: the preview is of the disturbance at the point the
  vehicle is at, not along a trajectory the predictor would have to guess (a controller that
  plans a trajectory, the NMPC, can re-evaluate the same components along it);
* the elevation zeta above the vehicle (eq. `WaveEquation`) and, now, the particle velocity
  (u_p, w_p) at the vehicle centre (eqs. `ParticleVelocityX/Z`), for diagnostics;
* the predictable window (``window``, eq. `dswp_time_period` relative to now) of the
  retained components, and preview_valid = 1 when the record is full and the whole
  horizon [0, N dt] lies inside the window.

Defaults and why
----------------
record_length T_M = 60 s
    The window start x_P / c_min - T_M must be <= 0: the slowest component of the band
    (0.5 Hz, c_g = 1.56 m/s) needs T_M >= x_P / 1.56 m/s, 32 s at the paper's x_P = 50 m, so
    60 s serves a vehicle up to ~90 m down-wave of the buoy (raise it for a longer
    distance). A longer record buys frequency resolution the least-squares fit hardly needs:
    on W1 its error of zeta at 0-5 s look-ahead is 0.029-0.096 std(zeta), against
    0.027-0.083 for 120 s and 0.026-0.090 for 300 s, and that of the loads at 0-2 s within
    0.005 of theirs (``benchmarks/dswp_report.py``), while the cost of a step grows with the number of
    components, 2 (f_max - f_min) T_M for oversampling 2 (57 at 60 s), and a shorter record
    assumes stationarity over less time. The scenarios keep the paper's 300 s warm-up.
estimator = "ls", oversampling 2, ridge 1e-3
    Measured against "fft" in the report (the FFT's error floor is the leakage of the jump
    between the record's ends; ``estimators``).
f_min, f_max = 0.03, 0.5 Hz (frequency thresholds)
    The band a wave buoy reports (the measured spectra of Table I span 0.025-0.48 Hz): below
    it the record holds too few periods, above it the waves hardly reach the vehicle's
    depth (e^{kz} = 0.007 at 0.5 Hz and 5 m) and travel too slowly to be in the window. The
    band must hold all the record's energy even where the loads do not need it: what lies
    outside it leaks into the fit of the components inside.
amplitude_threshold = 0.02 (amplitude threshold, relative to the largest component)
    Drops the estimator's floor of tiny components, which otherwise set the window's
    extreme speeds. On W1 (report) 0.02 raises the error of zeta now from 0.026 to 0.029
    std(zeta) and leaves the loads' error unchanged; 0.1 makes it 0.10.
dispersion = "finite", window_velocity = "group"
    The exact dispersion relation on the 54 m site (the paper's k = omega^2 / g is 5 % short
    of it at the spectral peak of W3, 0.09 Hz, and 44 % at 0.04 Hz) and the group velocity,
    at which a band's information travels; "deep" and "phase" give the paper's forms.
second_order = False
    The measured record already contains the bound second-order waves (eq. `WaveEquation`'s
    second sum) as spectral content near 2 omega; the estimators take it for free
    first-order components. Adding the second-order terms of the retained components on
    top (second_order = True) counts that content twice. Off, the bound waves are propagated
    as free waves, an error of second order in steepness. On the resampled W1-W3 seas both
    are negligible: the self-interaction terms of many small components are tiny, and
    switching it on changes no error of the report in its third decimal.
update_interval = 1
    The estimate is refreshed every step (affordable: ``benchmarks/dswp_report.py``). With
    update_interval = n it is refreshed every n steps and the stored components are
    propagated in between (their phases are in absolute time).
preview_from = "record" (PREVIEW_FROM), mission_start = 300 s
    When the predictions start. "record": as soon as the record is full (t = T_M - dt,
    59.9 s with the default record), so that the FF, the NMPC and the EKF (which the FF and
    NMPC scenarios give tau_pred[0]) use the preview during the warm-up too, and enter the
    mission already in their preview-fed regime. "mission": from ``mission_start`` on (the
    scenario binds it to ``experiment.warmup``), the paper's "the initial 300s were used to
    accumulate a temporal record of the wave elevation, after which continuous wave
    predictions are produced for the final 300s": before it every output but record_fill is
    zero, as before a full record, and the record keeps filling.
noise_std = 0
    Optional Gaussian measurement noise on the buoy elevation, counter-based: the draw of
    sample k comes from ``np.random.default_rng([noise_seed, k, NOISE_STREAM])``, a stream
    that cannot coincide with the vehicle's sensor noise of the same seed.

Ports (a contract with the FMU adapter; element order matters)
    inputs  "zeta_buoy" = [zeta at the buoy at t_k] [m]
            "x_hat"     = [x, depth, theta, u, w, q] state estimate (depth positive down)
    outputs "tau_pred"  = rows j = 0..max_horizon of [X, Z, M], flattened row-major; rows
                          beyond N are zero
            "dtau_dnu"  = rows j = 0..max_horizon of d tau_pred / d nu (3 x 3, rows [X, Z, M],
                          columns [u, w, q], row-major): how the load's relative terms
                          (``physics``) change with the vehicle's velocity, for a model that
                          moves away from the estimate over its horizon (the NMPC); zero
                          with the paper's absolute forms
            "zeta_pred" = zeta at the vehicle's x at t_k + j dt, j = 0..max_horizon
            "v_p_pred"  = [u_p, w_p] wave-frame particle velocity at the vehicle now (w up)
            "window_start", "window_end" = [s] relative to t_k
            "preview_valid" = [1.0 or 0.0]
            "record_fill" = [fraction of the record filled, 0..1]
Before the record is full, with preview_from = "mission" before the mission starts, or with the
estimate above the surface (depth < 0, where the load model ends), every output but
record_fill is zero. The outputs at t_k include
the sample zeta_buoy(t_k) (direct feedthrough of both inputs); ``advance`` then stores it.
Hidden state (``get_state``): the record, the sample counter and the components of the last
update.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Optional

import numpy as np

from .. import checks, frames, limits
from ..component import Component
from ..parameters import TABLE_II, BlueROV2
from ..waves import dispersion as waves_dispersion
from ..waves import loads, physics
from ..waves.kinematics import WaveComponents
from . import estimators, window

ESTIMATORS = ("ls", "fft")
PREVIEW_FROM = ("record", "mission")     # when predictions start (module docstring)
MISSION_START_DEFAULT = 300.0
NOISE_STREAM = 0x44535750  # "DSWP": keeps the buoy-noise draws apart from other streams

RECORD_LENGTH_DEFAULT = 60.0
F_MIN_DEFAULT = 0.03
F_MAX_DEFAULT = 0.5
AMPLITUDE_THRESHOLD_DEFAULT = 0.02
N_DEFAULT = 20


@dataclass(frozen=True)
class Estimate:
    """The spectrum of one record: every estimated component and which ones are retained."""

    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray               # at the buoy: zeta(x_buoy, t) = sum a cos(omega t - phase)
    retained: np.ndarray            # bool mask over the components above
    waves: Optional[WaveComponents]  # the retained components, in the wave frame's x

    @property
    def frequency(self) -> np.ndarray:
        return self.omega / (2.0 * np.pi)


def _flag(name: str, value) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


class DSWP(Component):
    """DSWP wave and wave-load predictor (see the module docstring for the parameters)."""

    def __init__(self, *, record_length: float = RECORD_LENGTH_DEFAULT, dt: float = 0.1,
                 update_interval: int = 1, f_min: float = F_MIN_DEFAULT,
                 f_max: float = F_MAX_DEFAULT,
                 amplitude_threshold: float = AMPLITUDE_THRESHOLD_DEFAULT,
                 dispersion: str = "finite", window_velocity: str = "group",
                 N: int = N_DEFAULT, max_horizon: Optional[int] = None, buoy_x: float = 0.0,
                 water_depth: float = 54.0, noise_std: float = 0.0, noise_seed: int = 0,
                 estimator: str = "ls", oversampling: int = 2, ridge: float = 1e-3,
                 second_order: bool = False, n_strips: int = loads.DEFAULT_N_STRIPS,
                 relative_velocity: Optional[bool] = None, munk: str = "absolute",
                 drag: str = "absolute", wave_inertia: str = "paper",
                 strip_velocity: str = "centre", fluid_acceleration: str = "earth",
                 froude_krylov_moment: str = "none", preview_from: str = "record",
                 mission_start: float = MISSION_START_DEFAULT, params: BlueROV2 = TABLE_II):
        self.dt = checks.positive("dt", dt)
        self.record_length = checks.positive("record_length", record_length)
        if self.record_length > limits.RECORD_LENGTH or self.record_length / self.dt > limits.RECORD_SAMPLES:
            raise ValueError(f"record_length must be <= {limits.RECORD_LENGTH:g} s and <= {limits.RECORD_SAMPLES} "
                             f"samples of dt = {self.dt!r} s (components/limits.py), got {record_length!r}")
        J = int(round(self.record_length / self.dt))
        if J < 4 or abs(J * self.dt - self.record_length) > 1e-9 * self.record_length:
            raise ValueError(f"record_length must be a whole number (>= 4) of dt = {self.dt!r} s, "
                             f"got {record_length!r}")
        self.n_samples = J
        self.update_interval = checks.integer("update_interval", update_interval, minimum=1,
                                              maximum=limits.UPDATE_INTERVAL)
        self.f_min, self.f_max = estimators._band(f_min, f_max)
        self.amplitude_threshold = checks.non_negative("amplitude_threshold", amplitude_threshold)
        if self.amplitude_threshold > 1.0:
            raise ValueError(f"amplitude_threshold must be in [0, 1] (relative to the largest "
                             f"component), got {amplitude_threshold!r}")
        if dispersion not in window.DISPERSIONS:
            raise ValueError(f"dispersion must be one of {window.DISPERSIONS}, got {dispersion!r}")
        if window_velocity not in window.VELOCITIES:
            raise ValueError(f"window_velocity must be one of {window.VELOCITIES}, "
                             f"got {window_velocity!r}")
        self.dispersion, self.window_velocity = dispersion, window_velocity
        self.N = checks.integer("N", N, minimum=0)
        self.max_horizon = self.N if max_horizon is None else checks.integer(
            "max_horizon", max_horizon, minimum=0)
        if self.N > self.max_horizon:
            raise ValueError(f"N must be <= max_horizon = {self.max_horizon}, got {self.N}")
        self.buoy_x = float(checks.finite("buoy_x", buoy_x, shape=()))
        self.water_depth = checks.positive("water_depth", water_depth)
        self.noise_std = checks.non_negative("noise_std", noise_std)
        self.noise_seed = checks.integer("noise_seed", noise_seed, minimum=0)
        if estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
        self.estimator = estimator
        if preview_from not in PREVIEW_FROM:
            raise ValueError(f"preview_from must be one of {PREVIEW_FROM}, got {preview_from!r}")
        self.preview_from = preview_from
        self.mission_start = checks.non_negative("mission_start", mission_start)
        self.second_order = _flag("second_order", second_order)
        # The same load model as the true sea (components.waves.physics).
        self.physics = physics.from_flags(
            physics.Physics(munk=munk, drag=drag, wave_inertia=wave_inertia,
                            strip_velocity=strip_velocity, fluid_acceleration=fluid_acceleration,
                            froude_krylov_moment=froude_krylov_moment), relative_velocity)
        self.n_strips = checks.integer("n_strips", n_strips, minimum=1, maximum=limits.STRIPS)
        if not isinstance(params, BlueROV2):
            raise ValueError(f"params must be a BlueROV2, got {type(params).__name__}")
        self.params = params
        if f_max > 0.5 / self.dt:
            raise ValueError(f"f_max must be <= the Nyquist frequency {0.5 / self.dt!r} Hz, "
                             f"got {f_max!r}")
        self._ls = (estimators.LeastSquares(J, self.dt, self.f_min, self.f_max,
                                            oversampling, ridge)
                    if estimator == "ls" else None)
        # The estimators' frequency grid is fixed by the parameters, so the wavenumbers and
        # propagation speeds of its components are computed once, here.
        if self._ls is not None:
            omega = self._ls.omega.copy()
        else:
            omega = 2.0 * np.pi * estimators.fft_bins(J, self.dt, self.f_min, self.f_max) / (J * self.dt)
        if omega.size == 0:
            raise ValueError(f"the band [{self.f_min!r}, {self.f_max!r}] Hz holds no FFT bin of a "
                             f"{self.record_length!r} s record")
        self.omega = omega
        self._k = (waves_dispersion.wavenumber(omega, self.water_depth, self.params.g)
                   if self.dispersion == "finite"
                   else waves_dispersion.deep_water_wavenumber(omega, self.params.g))
        self._speed = window.speeds(omega, self.water_depth, self.window_velocity,
                                    self.dispersion, self.params.g)
        for arr in (self.omega, self._k, self._speed):
            arr.setflags(write=False)
        self._lead = np.arange(self.N + 1) * self.dt
        self._buffer = np.zeros(J - 1)   # ring of the last J - 1 samples
        self._count = 0                  # samples recorded so far = index of the next one
        self._stored: Optional[Estimate] = None
        self._cache = None               # (key, Estimate): the estimate of the current step

    # ------------------------------------------------------------------ inputs
    def _inputs(self, inputs):
        zeta = checks.port(inputs, "zeta_buoy", 1)
        x_hat = checks.port(inputs, "x_hat", 6)
        return float(zeta[0]), x_hat

    def _measured(self, zeta: float) -> float:
        """The buoy sample of index self._count, with its measurement noise."""
        if self.noise_std == 0.0:
            return zeta
        rng = np.random.default_rng([self.noise_seed, self._count, NOISE_STREAM])
        return zeta + self.noise_std * float(rng.standard_normal())

    @property
    def record_fill(self) -> float:
        return min(self._count + 1, self.n_samples) / self.n_samples

    def _predicting(self, t: float) -> bool:
        """False before the mission's first sample with preview_from = "mission"."""
        return self.preview_from == "record" or t >= self.mission_start - 0.5 * self.dt

    def _full(self) -> bool:
        return self._count + 1 >= self.n_samples

    def _update_due(self) -> bool:
        return self._full() and (self._count + 1 - self.n_samples) % self.update_interval == 0

    # ------------------------------------------------------------------ estimation
    def record(self, zeta_now: float) -> np.ndarray:
        """The record ending with the (measured) sample ``zeta_now``, oldest first."""
        m = self.n_samples - 1
        head = self._count % m
        return np.concatenate((self._buffer[head:], self._buffer[:head], [zeta_now]))

    def _estimate(self, t: float, zeta_now: float) -> Estimate:
        key = (self._count, float(t), zeta_now)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        y = self.record(zeta_now)
        t_start = t - (self.n_samples - 1) * self.dt
        if self._ls is not None:
            a, _, phase = self._ls.components(y, t_start)
        else:
            a, _, phase = estimators.fft_components(y, self.dt, t_start, self.f_min, self.f_max)
        est = self._make_estimate(a, phase)
        self._cache = (key, est)
        return est

    def _make_estimate(self, a, phase) -> Estimate:
        """Thresholds applied to the components (a, phase) on the grid ``self.omega``."""
        peak = a.max()
        keep = (a > 0.0) & (a >= self.amplitude_threshold * peak)
        waves = None
        if keep.any():
            # k from the dispersion relation chosen ("finite" or "deep"), computed once; the
            # phases are those at the buoy, moved to x = 0 so that the sea is evaluated at
            # the vehicle's own x: a cos(k (x - x_buoy) - omega t + eps)
            # The grid and the parameters were checked once, in the constructor, and the
            # estimators' amplitudes are >= 0: no per-step validation (set_state checks its
            # own amplitudes and phases before coming here).
            k = self._k[keep]
            waves = WaveComponents._prevalidated(a[keep], self.omega[keep], k,
                                                 phase[keep] - k * self.buoy_x, self.water_depth,
                                                 self.second_order, self.params.g)
        for arr in (a, phase, keep):
            arr.setflags(write=False)
        return Estimate(a, self.omega, phase, keep, waves)

    def estimate(self, t: float, inputs) -> Optional[Estimate]:
        """The components the outputs at t_k use (None before the record is full)."""
        zeta, _ = self._inputs(inputs)
        if not self._full():
            return None
        if self._update_due() or self._stored is None:
            return self._estimate(float(t), self._measured(zeta))
        return self._stored

    # ------------------------------------------------------------------ prediction
    def window(self, est: Estimate, x: float) -> tuple[float, float]:
        """(window_start, window_end) [s] relative to now for the vehicle at x: eq.
        `dswp_time_period` over the retained components (``window.predictable_window``,
        with the speeds of the grid computed once)."""
        lag = (x - self.buoy_x) / self._speed[est.retained]
        return float(lag.max() - self.record_length), float(lag.min())

    def output(self, t: float, inputs) -> Dict[str, np.ndarray]:
        t = float(checks.finite("t", t, shape=()))
        est = self.estimate(t, inputs)
        _, x_hat = self._inputs(inputs)
        rows = self.max_horizon + 1
        out = {"tau_pred": np.zeros(3 * rows), "dtau_dnu": np.zeros(9 * rows), "zeta_pred": np.zeros(rows),
               "v_p_pred": np.zeros(2), "window_start": np.zeros(1), "window_end": np.zeros(1),
               "preview_valid": np.zeros(1), "record_fill": np.array([self.record_fill])}
        if est is None or est.waves is None or x_hat[1] < 0.0 or not self._predicting(t):
            # No record yet, or an estimate above the surface (where the load model ends), or
            # (preview_from "mission") the mission not yet started: no preview (preview_valid = 0).
            return out
        waves = est.waves
        x, depth, theta = x_hat[0], x_hat[1], x_hat[2]
        times = t + self._lead
        # x_hat is checked (finite) by _inputs, the times are the predictor's own grid.
        if self.physics.needs_velocity:
            tau, jac = loads.horizon_loads(waves, x, depth, theta, times, self.params, self.n_strips,
                                           self.physics, nu=x_hat[3:], jacobian=True)
            out["dtau_dnu"][:jac.size] = jac.ravel()
        else:
            tau = loads.horizon_loads(waves, x, depth, theta, times, self.params, self.n_strips,
                                      self.physics)
        out["tau_pred"][:tau.size] = tau.ravel()
        # The kernels of WaveComponents.elevation / .velocity on points already checked (the
        # load model above refuses a pose outside the water column).
        out["zeta_pred"][:times.size] = waves._elevation(np.full(times.size, x), times)
        u, w, _, _ = waves._kinematics(np.array([x]), np.array([frames.depth_to_z(depth)]), np.array([t]))
        out["v_p_pred"][:] = (float(u[0]), float(w[0]))
        start, end = self.window(est, x)
        out["window_start"][0], out["window_end"][0] = start, end
        out["preview_valid"][0] = float(start <= 0.0 and end >= self._lead[-1])
        return out

    def advance(self, t: float, h: float, inputs) -> None:
        t = float(checks.finite("t", t, shape=()))
        h = checks.positive("h", h)
        if abs(h - self.dt) > 1e-9 * self.dt:
            raise ValueError(f"h must equal the predictor's dt = {self.dt!r} s, got {h!r}")
        zeta, _ = self._inputs(inputs)
        measured = self._measured(zeta)
        if self._update_due() or (self._full() and self._stored is None):
            self._stored = self._estimate(t, measured)
        self._buffer[self._count % (self.n_samples - 1)] = measured
        self._count += 1
        self._cache = None

    # ------------------------------------------------------------------ state
    def get_state(self):
        stored = None
        if self._stored is not None:
            stored = {"amplitude": self._stored.amplitude.tolist(),
                      "phase": self._stored.phase.tolist()}
        return {"buffer": self._buffer.tolist(), "count": int(self._count), "components": stored}

    def set_state(self, state):
        try:
            buffer, count, stored = state["buffer"], state["count"], state["components"]
        except (KeyError, TypeError):
            raise ValueError(f"DSWP state must have keys 'buffer', 'count' and 'components', "
                             f"got {state!r}") from None
        buffer = checks.finite("state.buffer", buffer, shape=(self.n_samples - 1,)).copy()
        count = checks.integer("state.count", count, minimum=0)
        est = None
        if stored is not None:
            try:
                a, phase = stored["amplitude"], stored["phase"]
            except (KeyError, TypeError):
                raise ValueError(f"state.components must have keys 'amplitude' and 'phase', "
                                 f"got {stored!r}") from None
            n = self.omega.shape
            a = checks.finite("state.components.amplitude", a, shape=n).copy()
            phase = checks.finite("state.components.phase", phase, shape=n).copy()
            if np.any(a < 0.0):
                raise ValueError(f"state.components.amplitude must be >= 0, got {a.tolist()!r}")
            est = self._make_estimate(a, phase)
        self._buffer, self._count, self._stored, self._cache = buffer, count, est, None
