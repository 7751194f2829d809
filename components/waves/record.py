"""A measured surface elevation record at the buoy, and the linear sea that reproduces it.

The record is a CSV of time [s] and elevation zeta [m] (``components.waves.tables``: the
header names the units, e.g. ``time [s],elevation [m]``), at any sample rate of at least
``MIN_RATE``. Its sample k is taken as the elevation at the buoy at the run's time
t_0 + (tau_k - tau_0): the record starts with the run.

The fit (``fit_record``). Over the span the run uses, T = N dt_r (the first N samples, N dt_r
covering the run, or the whole record if it is shorter), the record is decomposed on the
frequencies of its own discrete Fourier transform, f_n = n / T:

    zeta(t) = zeta_mean + sum_n a_n cos(eps_n - omega_n t) + residual,   omega_n = 2 pi f_n

keeping the components of the band [f_lo, f_hi]: f_lo the lowest frequency the finite-depth
sea supports (``dispersion.shallow_water_frequency``, and at least 1 / T), f_hi the lowest of
the record's Nyquist frequency, the loop step's (0.5 / h) and ``F_MAX``. On a uniformly sampled
record these are the least-squares fit of those frequencies (they are orthogonal on the
samples), computed by an FFT; the mean is not a wave and is removed. The residual (written
into summary.json) is rms(zeta - zeta_mean - fit) / rms(zeta - zeta_mean) over the samples,
the fit evaluated from the components themselves: what the band leaves out (energy below
f_lo or above f_hi, noise) and nothing else. Time stamps that depart from a uniform grid by
more than ``JITTER`` of the interval are resampled onto one (linear interpolation, the mean
interval) first; stamps rounded in the file (0.781 for 1 / 1.28 s) are not.

The components are a sea of period T: at the buoy it reproduces the record over [t_0, t_0 + T]
and repeats it after (a record shorter than the run says so in the run's notes); propagated to
the vehicle with the dispersion relation (``WaveField``), a component of group velocity c_g
brings to x_P what passed the buoy x_P / c_g earlier, so over the first x_P / c_g of the run
the vehicle sees the end of the record wrapped round (within the warm-up of the paper's runs).
The sea is linear (first order): the record already holds its bound second-order waves, which
are fitted as free components, as the DSWP predictor does (``components.dswp.predictor``).

Hs and Tp of the record: Hs = 4 std(zeta) (4 sqrt(m0), m0 the variance of the record), Tp
the period of the largest density of its Welch estimate (Hann windows of ``WELCH_SEGMENT`` s,
or of the whole span if it is shorter, overlapping by half).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..parameters import GRAVITY
from . import dispersion, tables
from .kinematics import WaveComponents
from .tables import SeaDataError

MIN_RATE = 1.0          # Hz: the slowest sampling accepted (a buoy samples at 1.28 Hz or faster)
GAP_FACTOR = 1.5        # an interval longer than this many times the median one is a gap
JITTER = 0.01           # of the interval: time stamps within it of a uniform grid are taken as one
# Hz: the highest component fitted. Above it a wave buoy resolves nothing (NDBC reports to
# 0.485 Hz, CDIP to 0.58 Hz, a 1.28 Hz Datawell record to its Nyquist 0.64 Hz) and no wave
# reaches a vehicle below the surface (e^{kz} = 2e-2 at 1 Hz and 1 m).
F_MAX = 1.0
# The WaveField FMU's ``record_sea`` parameter takes at most this many components: a fitted
# span T needs about T (f_hi - f_lo) of them (a 600 s run at F_MAX: 588).
COMPONENTS_MAX = 2048
WELCH_SEGMENT = 256.0   # s
METHOD = ("least squares on the record's DFT frequencies n / T over the fitted span T "
          "(an FFT of the uniformly sampled record), band [f_lo, f_hi], mean removed")


@dataclass(frozen=True, eq=False)
class Record:
    """A checked elevation record: t [s] strictly increasing, zeta [m] finite."""

    t: np.ndarray
    zeta: np.ndarray
    source: str

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def interval(self) -> float:
        """The mean sample interval [s]."""
        return self.duration / (self.t.size - 1)


def check_record(t, zeta, *, where: str = "record", labels=None) -> Record:
    """A :class:`Record` of ``(t, zeta)`` once it passes: at least 2 samples, every value finite
    (an empty or non-finite cell is a gap), times strictly increasing, a mean sample rate of at
    least ``MIN_RATE`` and no interval longer than ``GAP_FACTOR`` times the median one."""
    t = np.asarray(t, dtype=float).ravel()
    zeta = np.asarray(zeta, dtype=float).ravel()

    def at(i: int) -> str:
        return labels[i] if labels is not None else f"sample {i}"

    if t.size != zeta.size:
        raise SeaDataError(f"{where}: {t.size} times but {zeta.size} elevations")
    if t.size < 2:
        raise SeaDataError(f"{where}: {t.size} sample(s); a record needs at least 2")
    bad = tables.first_non_finite({"time": t, "elevation": zeta})
    if bad:
        raise SeaDataError(f"{where}, {at(bad.index)}: the {bad.name} is {bad.value!r}: a gap in the "
                           f"record ({bad.count} such sample(s)); a record must be continuous")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise SeaDataError(f"{where}, {at(i)}: the time {float(t[i])!r} s does not increase (after "
                           f"{float(t[i - 1])!r} s); times must be strictly increasing")
    mean = (t[-1] - t[0]) / (t.size - 1)
    if mean > 1.0 / MIN_RATE:
        raise SeaDataError(f"{where}: sampled every {mean:.4g} s ({1.0 / mean:.4g} Hz); a record needs "
                           f"a sample rate of at least {MIN_RATE:g} Hz")
    median = float(np.median(dt))
    bad = np.flatnonzero(dt > GAP_FACTOR * median)
    if bad.size:
        i = int(bad[0])
        raise SeaDataError(f"{where}, {at(i + 1)}: {dt[i]:.4g} s without a sample after t = {float(t[i])!r} s "
                           f"(the record is sampled every {median:.4g} s): a gap "
                           f"({bad.size} gap(s)); a record must be continuous")
    return Record(t, zeta, where)


def read_record(path, where: str = "record") -> Record:
    """The checked record of a CSV file (module docstring)."""
    table = tables.read(path, ("s", "m"), "record CSV", "" if where == "record" else where)
    t, zeta = table.columns
    rec = check_record(t, zeta, where=f"{where} {table.path}", labels=[f"line {n}" for n in table.lines])
    return Record(rec.t, rec.zeta, str(path))


@dataclass(frozen=True, eq=False)
class RecordSea:
    """The linear sea fitted to a record: zeta(x_buoy, t) = sum a cos(phase - 2 pi f t)
    (t the run's time), plus what the fit did."""

    frequency: np.ndarray      # Hz, f_n = n / T
    amplitude: np.ndarray      # m
    phase: np.ndarray          # rad, at the buoy
    source: str
    span: float                # s, T
    samples: int               # N
    interval: float            # s, of the fitted samples
    resampled: bool
    band: tuple                # (f_lo, f_hi) Hz
    mean: float                # m, removed
    residual: float            # rms(misfit) / rms(zeta - mean)
    Hs: float
    Tp: float
    record_duration: float     # s, of the whole record

    @property
    def n_components(self) -> int:
        return int(self.frequency.size)

    def waves(self, depth: float, buoy_x: float = 0.0, g: float = GRAVITY) -> WaveComponents:
        """The components as a first-order sea on water of ``depth`` (finite-depth dispersion),
        with the buoy at ``buoy_x``: eps = phase - k x_buoy, so that
        zeta(x_buoy, t) = sum a cos(phase - omega t)."""
        return record_waves(self.frequency, self.amplitude, self.phase, depth, buoy_x, g)

    def describe(self) -> str:
        return (f"record {self.source} ({self.samples} samples every {self.interval:.4g} s over "
                f"{self.span:g} s, {self.n_components} components {self.band[0]:.4g}-{self.band[1]:.4g} Hz, "
                f"residual {100.0 * self.residual:.2f} %): Hs {self.Hs:.3f} m, Tp {self.Tp:.2f} s")

    def summary(self) -> dict:
        return {"kind": "record", "file": self.source, "method": METHOD,
                "record_duration_s": self.record_duration, "span_s": self.span, "samples": self.samples,
                "interval_s": self.interval, "resampled": self.resampled,
                "band_Hz": list(self.band), "components": self.n_components,
                "mean_removed_m": self.mean, "residual": self.residual,
                "residual_definition": "rms(zeta - mean - fit) / rms(zeta - mean) over the fitted samples",
                "Hs_m": self.Hs, "Tp_s": self.Tp,
                "Hs_definition": "4 std(zeta) over the fitted span",
                "Tp_definition": f"1 / f of the largest density of the Welch estimate ({WELCH_SEGMENT:g} s Hann windows)"}


def record_waves(frequency, amplitude, phase, depth: float, buoy_x: float = 0.0,
                 g: float = GRAVITY) -> WaveComponents:
    """The first-order sea of components given at the buoy (see :meth:`RecordSea.waves`)."""
    omega = 2.0 * np.pi * np.asarray(frequency, dtype=float)
    k = dispersion.wavenumber(omega, depth, g)
    return WaveComponents(amplitude=amplitude, omega=omega, k=k,
                          phase=np.asarray(phase, dtype=float) - k * buoy_x, depth=depth,
                          second_order=False, g=g)


def fit_record(record: Record, *, depth: float, run_start: float = 0.0,
               run_span: Optional[float] = None, step: Optional[float] = None,
               g: float = GRAVITY) -> RecordSea:
    """The linear sea of ``record`` (module docstring) in the time of a run that starts at
    ``run_start`` [s] with the record's first sample, over the first ``run_span`` seconds of the
    record (None: all of it)."""
    t, zeta = record.t, record.zeta
    n = t.size
    h = record.interval
    grid = t[0] + np.arange(n) * h
    resampled = bool(np.max(np.abs(t - grid)) > JITTER * h)
    z = np.interp(grid, t, zeta) if resampled else zeta
    N = n if run_span is None else min(n, max(2, int(math.ceil(run_span / h - 1e-9))))
    z = z[:N]
    T = N * h
    lo = max(dispersion.shallow_water_frequency(depth, g), 1.0 / T)
    hi = min(0.5 / h, F_MAX, math.inf if step is None else 0.5 / step)
    spectrum_ = np.fft.rfft(z - z.mean())
    n_f = np.arange(spectrum_.size)
    f_all = n_f / T
    # Strictly below the record's Nyquist frequency: its bin has no phase information.
    keep = (f_all >= lo - 1e-12) & (f_all <= hi + 1e-12) & (2 * n_f < N)
    if not keep.any():
        raise SeaDataError(f"{record.source}: no component of the record's {T:g} s span lies in the band "
                           f"[{lo:.4g}, {hi:.4g}] Hz the sea supports")
    if keep.sum() > COMPONENTS_MAX:
        raise SeaDataError(f"{record.source}: the fitted span of {T:g} s needs {int(keep.sum())} components "
                           f"in [{lo:.4g}, {hi:.4g}] Hz; at most {COMPONENTS_MAX} are supported (the "
                           f"WaveField FMU's record_sea): a shorter run uses a shorter span")
    X = spectrum_[keep]
    f = f_all[keep]
    a = 2.0 * np.abs(X) / N
    # X_n = sum z_j e^{-i omega_n j h}: z_j = sum a_n cos(omega_n (t_j - t_s) + arg X_n) with
    # t_j = t_s + j h the run's times, i.e. a cos(phase - omega t), phase = omega t_s - arg X.
    phase = np.mod(2.0 * np.pi * f * run_start - np.angle(X), 2.0 * np.pi)
    times = run_start + np.arange(N) * h
    fitted = np.empty(N)
    for j in range(0, N, 2048):        # the fit evaluated from the components, in blocks
        block = times[j:j + 2048]
        fitted[j:j + 2048] = np.cos(phase[None, :] - 2.0 * np.pi * block[:, None] * f[None, :]) @ a
    mean = float(z.mean())
    rms = float(np.sqrt(np.mean((z - mean) ** 2)))
    if rms == 0.0:
        raise SeaDataError(f"{record.source}: the elevation is constant ({mean!r} m): no sea")
    residual = float(np.sqrt(np.mean((z - mean - fitted) ** 2)) / rms)
    from scipy import signal     # here: the FMUs evaluate a fitted sea, they never fit one

    nper = min(N, int(round(WELCH_SEGMENT / h)))
    fw, Pw = signal.welch(z - mean, fs=1.0 / h, window="hann", nperseg=nper, detrend=False)
    fw, Pw = fw[1:], Pw[1:]
    return RecordSea(frequency=f, amplitude=a, phase=phase, source=record.source, span=T, samples=N,
                     interval=h, resampled=resampled, band=(float(lo), float(hi)), mean=mean,
                     residual=residual, Hs=4.0 * rms, Tp=float(1.0 / fw[int(np.argmax(Pw))]),
                     record_duration=record.duration)
