"""Measured one-sided variance density spectra S(f) [m^2/Hz] read from files, and the checks
that keep them inside what the finite-depth sea of ``components.waves`` supports.

Formats (``read_spectrum`` tells them apart by their content):

* a plain CSV: one column in Hz (the frequency), one in m^2/Hz (the density), the units named
  by the header (``components.waves.tables``), e.g. ``frequency [Hz],density [m^2/Hz]``;
  read with the standard library;
* NDBC's spectral wave density files (``swden``: the historical yearly and monthly files, with
  or without the minute column, and the realtime ``.data_spec`` files), one spectrum per time
  stamp; NDBC writes a missing value as 999.00 (or 9999.00, "MM");
* CDIP's netCDF files (``waveEnergyDensity`` over ``waveTime`` and ``waveFrequency``), one
  spectrum per time stamp.

The buoy formats are read through the field's library wavespectra (``read_ndbc_ascii``;
``read_netcdf`` with CDIP's variable names), in the optional extra ``buoy``
(``pip install -e ".[buoy]"``, with netCDF4 for CDIP's files; chosen over MHKiT's
``mhkit.wave.io`` by measurement, docs/choices.md).
Without it the error names the extra. Of a file with several spectra ``time`` (the scenario's
``[sea] spectrum_time``, UTC, e.g. "2023-01-01 01:40") picks one.

Checks (``check_spectrum``; each failure a :class:`SeaDataError` naming the bin, its
frequency and where it is in the file): at least ``MIN_BINS`` bins and at most
``SPECTRUM_BINS_MAX`` (what the WaveField FMU's ``spectrum`` takes), every frequency and density
finite, densities >= 0, frequencies > 0 and strictly increasing, and every bin holding energy
inside the band the sea supports: at or above ``dispersion.shallow_water_frequency`` of the
site's depth (below it the waves are shallow-water waves) and below the Nyquist frequency
0.5 / h of the loop's step h (the buoy is sampled at h). A zero-density bin outside the band
is kept (it adds nothing; NDBC's first bin, 0.02 Hz, lies below the band of a 54 m site).

What is reported of a spectrum (``MeasuredSpectrum.summary``): Hs = 4 sqrt(m0) with
m0 = sum S_i df_i over the bins of ``spectrum.bin_widths`` (the m0 a sea synthesised from
these bins carries; MHKiT's ``frequency_moment`` gives the same with these bin widths, IEC
62600-101's m_0), and Tp = 1 / f_p, f_p the frequency of the largest density.
"""
from __future__ import annotations

import datetime as _dt
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Tuple

import numpy as np

from ..parameters import GRAVITY
from . import dispersion, spectrum, tables
from .tables import SeaDataError

MIN_BINS = 8
# The WaveField FMU's ``spectrum`` parameter takes at most this many bins (NDBC reports 47,
# CDIP 64).
SPECTRUM_BINS_MAX = 128
FORMATS = ("csv", "ndbc", "cdip")
EXTRA = "buoy"
INSTALL_HINT = f'pip install -e ".[{EXTRA}]"'
# NDBC's missing-value marks in the spectral files (its "MM" reads as NaN).
NDBC_MISSING = (999.0, 9999.0)


@dataclass(frozen=True, eq=False)
class MeasuredSpectrum:
    """A checked one-sided spectrum: f [Hz] strictly increasing, S [m^2/Hz] >= 0."""

    f: np.ndarray
    S: np.ndarray
    source: str                    # the file as given
    format: str                    # one of FORMATS
    time: Optional[str] = None     # the time stamp of the spectrum (NDBC, CDIP), UTC
    n_spectra: int = 1             # spectra in the file

    @property
    def Hs(self) -> float:
        """4 sqrt(m0), m0 over the bins (module docstring) [m]."""
        return spectrum.significant_height(self.f, self.S)

    @property
    def Tp(self) -> float:
        """1 / f_p, f_p the frequency of the largest density [s]."""
        return 1.0 / float(self.f[int(np.argmax(self.S))])

    def describe(self) -> str:
        when = f" at {self.time} UTC" if self.time else ""
        return (f"spectrum {self.source} ({self.format}{when}, {self.f.size} bins "
                f"{self.f[0]:.4g}-{self.f[-1]:.4g} Hz): Hs {self.Hs:.3f} m, Tp {self.Tp:.2f} s")

    def summary(self) -> dict:
        return {"kind": "spectrum", "file": self.source, "format": self.format, "time": self.time,
                "spectra_in_file": self.n_spectra, "bins": int(self.f.size),
                "f_min_Hz": float(self.f[0]), "f_max_Hz": float(self.f[-1]),
                "Hs_m": self.Hs, "Tp_s": self.Tp,
                "Hs_definition": "4 sqrt(m0), m0 = sum S_i df_i over the bins (spectrum.bin_widths)",
                "Tp_definition": "1 / f of the largest density"}


def supported_band(depth: float, step: Optional[float], g: float = GRAVITY) -> Tuple[float, float]:
    """[f_lo, f_hi) [Hz] of the sea on water of ``depth`` [m] sampled every ``step`` [s]
    (None: no upper bound)."""
    lo = dispersion.shallow_water_frequency(depth, g)
    hi = math.inf if step is None else 0.5 / step
    return lo, hi


def check_spectrum(f, S, *, depth: float, step: Optional[float] = None, where: str = "spectrum",
                   labels: Optional[Sequence[str]] = None, g: float = GRAVITY) -> Tuple[np.ndarray, np.ndarray]:
    """``(f, S)`` as float arrays once they pass the checks of the module docstring; else a
    :class:`SeaDataError` naming ``where`` and the bin (``labels[i]`` says where bin i is in
    the file, e.g. "line 12")."""
    f = np.asarray(f, dtype=float).ravel()
    S = np.asarray(S, dtype=float).ravel()
    if f.shape != S.shape:
        raise SeaDataError(f"{where}: {f.size} frequencies but {S.size} densities")
    n = f.size

    def at(i: int) -> str:
        return labels[i] if labels is not None else f"bin {i}"

    if n < MIN_BINS:
        raise SeaDataError(f"{where}: {n} bins; a spectrum needs at least {MIN_BINS}")
    if n > SPECTRUM_BINS_MAX:
        raise SeaDataError(f"{where}: {n} bins; at most {SPECTRUM_BINS_MAX} are supported (the "
                           f"WaveField FMU's spectrum parameter): merge or drop bins")
    bad = tables.first_non_finite({"frequency": f, "density": S})
    if bad:
        raise SeaDataError(f"{where}, {at(bad.index)}: the {bad.name} is {bad.value!r} (not finite; a "
                           f"missing value?){_more(bad.count)}")
    bad = np.flatnonzero(S < 0.0)
    if bad.size:
        i = int(bad[0])
        raise SeaDataError(f"{where}, {at(i)}: the density at {float(f[i])!r} Hz is {float(S[i])!r} m^2/Hz; a "
                           f"variance density is >= 0{_more(bad)}")
    if not f[0] > 0.0:
        raise SeaDataError(f"{where}, {at(0)}: the frequency {float(f[0])!r} Hz must be > 0")
    bad = np.flatnonzero(np.diff(f) <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise SeaDataError(f"{where}, {at(i)}: the frequency {float(f[i])!r} Hz does not increase (after "
                           f"{float(f[i - 1])!r} Hz at {at(i - 1)}); frequencies must be strictly increasing")
    if not np.any(S > 0.0):
        raise SeaDataError(f"{where}: every density is 0: no sea")
    lo, hi = supported_band(depth, step, g)
    for i in np.flatnonzero(S > 0.0):
        if not lo <= f[i] < hi:
            bound = (f"below {lo:.4g} Hz, the shallow-water limit k d = pi/10 on {depth:g} m of water"
                     if f[i] < lo else f"at or above {hi:.4g} Hz, the Nyquist frequency of the "
                     f"{step:g} s step")
            raise SeaDataError(f"{where}, {at(int(i))}: the bin at {float(f[i])!r} Hz holds energy "
                               f"({float(S[i])!r} m^2/Hz) {bound}; the finite-depth sea supports "
                               f"[{lo:.4g}, {hi:.4g}) Hz")
    return f, S


def _more(bad) -> str:
    """" (n more like it)" of an array of offending indices or a count."""
    n = bad if isinstance(bad, int) else int(np.size(bad))
    return f" ({n - 1} more like it)" if n > 1 else ""


# ---------------------------------------------------------------------------- reading
def detect_format(path, where: str = "spectrum") -> str:
    """"cdip" (a netCDF file), "ndbc" (a header of date columns and frequencies) or "csv"."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except FileNotFoundError:
        raise SeaDataError(f"{where} file {str(path)!r} does not exist") from None
    except OSError as exc:
        raise SeaDataError(f"{where} file {path} cannot be read: {exc.strerror or exc}") from None
    if head[:3] == b"CDF" or head[:8] == b"\x89HDF\r\n\x1a\n":
        return "cdip"
    first = next((line for line in head.decode("utf-8", "replace").splitlines() if line.strip()), "")
    words = first.lstrip("#").split()
    if words[:4] in (["YY", "MM", "DD", "hh"], ["YYYY", "MM", "DD", "hh"]):
        return "ndbc"
    return "csv"


def read_spectrum(path, time: Optional[str] = None, *, depth: float, step: Optional[float] = None,
                  where: str = "spectrum", g: float = GRAVITY) -> MeasuredSpectrum:
    """The checked spectrum of ``path`` (module docstring); ``time`` picks one spectrum of an
    NDBC or CDIP file (required when it holds several)."""
    path = Path(path)
    kind = detect_format(path, where)
    label = f"{where} {path}"
    if kind == "csv":
        if time is not None:
            raise SeaDataError(f"{label}: spectrum_time = {time!r} is for NDBC and CDIP files, which "
                               f"hold a spectrum per time stamp; a CSV holds one")
        table = tables.read(path, ("Hz", "m^2/Hz"), "spectrum CSV", "" if where == "spectrum" else where)
        f, S = table.columns
        f, S = check_spectrum(f, S, depth=depth, step=step, where=label,
                              labels=[f"line {n}" for n in table.lines], g=g)
        return MeasuredSpectrum(f, S, str(path), kind)
    stamps, f, S = (_read_ndbc if kind == "ndbc" else _read_cdip)(path, label)
    i = _pick(stamps, time, label)
    row = S[i]
    if kind == "ndbc":
        missing = np.flatnonzero(np.isin(row, NDBC_MISSING))
        if missing.size:
            j = int(missing[0])
            raise SeaDataError(f"{label}, spectrum at {stamps[i]}, {float(f[j])!r} Hz: the density reads "
                               f"{float(row[j])!r}, NDBC's mark of a missing value{_more(missing)}; pick "
                               f"another spectrum_time")
    labels = [f"spectrum at {stamps[i]}, column {j + 1} ({f[j]:g} Hz)" for j in range(f.size)]
    f, row = check_spectrum(f, row, depth=depth, step=step, where=label, labels=labels, g=g)
    return MeasuredSpectrum(f, row, str(path), kind, stamps[i], len(stamps))


def _pick(stamps: Sequence[str], time: Optional[str], label: str) -> int:
    if not stamps:
        raise SeaDataError(f"{label}: the file holds no spectrum")
    listing = (f"{len(stamps)} spectra, {stamps[0]} to {stamps[-1]} UTC" if len(stamps) > 1
               else f"one spectrum, at {stamps[0]} UTC")
    if time is None:
        if len(stamps) == 1:
            return 0
        raise SeaDataError(f"{label}: the file holds {listing}; pick one with [sea] spectrum_time "
                           f"= \"{stamps[0]}\"")
    wanted = _stamp(time)
    if wanted is None:
        raise SeaDataError(f"{label}: spectrum_time = {time!r} is not a date and time such as "
                           f"\"{stamps[0]}\" (UTC)")
    for i, s in enumerate(stamps):
        if _stamp(s) == wanted:
            return i
    raise SeaDataError(f"{label}: no spectrum at spectrum_time = {time!r}; the file holds {listing}")


def _stamp(text: str) -> Optional[_dt.datetime]:
    """A time stamp to the minute, as naive UTC ("2023-01-01 01:40", "2023-01-01T01:40:00Z")."""
    try:
        t = _dt.datetime.fromisoformat(str(text).strip().replace("Z", "+00:00"))
    except ValueError:
        return None
    if t.tzinfo is not None:
        t = t.astimezone(_dt.timezone.utc).replace(tzinfo=None)
    return t.replace(second=0, microsecond=0)


def _format_stamp(t: _dt.datetime) -> str:
    return t.strftime("%Y-%m-%d %H:%M")


def _library(what: str):
    try:
        import wavespectra  # noqa: F401  (the extra's reader)
    except ImportError:
        raise SeaDataError(f"{what}: reading NDBC and CDIP spectral files needs the optional extra "
                           f"'{EXTRA}' (wavespectra): {INSTALL_HINT}") from None
    return wavespectra


def _f64(values) -> np.ndarray:
    """Frequencies read as float32 (wavespectra's NDBC reader) back to the decimals written in the
    file: 7 significant digits hold every value a buoy file gives (0.0325, not 0.032499998)."""
    return np.array([float(f"{v:.7g}") for v in np.asarray(values, dtype=float)])


def _read_ndbc(path: Path, label: str):
    """(time stamps, f, S[time, f]) of an NDBC spectral wave density file, by wavespectra."""
    ws = _library(label)
    try:
        with warnings.catch_warnings():     # the library's own deprecation notices, not the user's
            warnings.simplefilter("ignore")
            ds = ws.read_ndbc_ascii(str(path))
    except Exception as exc:   # the library's own parse errors, named with the file
        raise SeaDataError(f"{label}: not a readable NDBC spectral wave density file "
                           f"(wavespectra: {type(exc).__name__}: {exc})") from None
    efth = ds["efth"]
    if "dir" in efth.dims:
        efth = efth.sum("dir")       # a 1-D file has a single direction bin, of width 1
    times = [_format_stamp(_dt.datetime.fromisoformat(str(t)[:19])) for t in efth["time"].values]
    return times, _f64(efth["freq"].values), np.asarray(efth.transpose("time", "freq").values, dtype=float)


def _read_cdip(path: Path, label: str):
    """(time stamps, f, S[time, f]) of a CDIP netCDF file (waveEnergyDensity over waveTime and
    waveFrequency), by wavespectra's netCDF reader with CDIP's variable names."""
    ws = _library(label)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = ws.read_netcdf(str(path), freqname="waveFrequency", specname="waveEnergyDensity",
                                timename="waveTime")
    except Exception as exc:
        raise SeaDataError(f"{label}: not a readable netCDF file (wavespectra: {type(exc).__name__}: "
                           f"{exc})") from None
    with ds:
        if "efth" not in ds or not {"time", "freq"} <= set(ds["efth"].dims):
            raise SeaDataError(f"{label}: not a CDIP spectral file: it has no waveEnergyDensity over "
                               f"waveTime and waveFrequency (variables: {sorted(ds.variables)})")
        efth = ds["efth"].transpose("time", "freq")
        times = [_format_stamp(_dt.datetime.fromisoformat(str(t)[:19])) for t in efth["time"].values]
        return times, _f64(efth["freq"].values), np.asarray(efth.values, dtype=float)
