"""A scenario's sea from data: ``[sea] spectrum`` (with ``spectrum_time``) or ``[sea] record``.

Read and checked when the scenario is parsed, before any FMU is built or loaded (a bad file is
a :class:`~orchestrator.scenario.ScenarioError` naming the key and the file, exit status 2),
then carried to the WaveField FMU as its parameters (``sea_state`` = "spectrum" or "record",
and the table ``spectrum`` or ``record_sea``: components/waves/wavefield_fmu.py), so that the
run, an SSP export and a study's runs need nothing but the scenario's values. The DSWP sees
the buoy's elevation only, as always.

* ``spectrum = "FILE"``: a measured spectrum (``components.waves.measured``: a CSV, NDBC or
  CDIP file), synthesised like the built-in W1-W3 (random phases from ``sea.seed``).
* ``record = "FILE"``: a measured elevation record at the buoy (``components.waves.record``),
  turned into the linear sea that reproduces it over the run.

Paths are relative to the scenario file's folder. The checks use the site's water depth
(``geometry.water_depth``, else the WaveField instance's ``water_depth``, else the FMU's 54 m)
and the loop's step (``experiment.step``); a record must also be at least as long as the
predictor's window (the DSWP instances' ``record_length``, else its 60 s).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional

import numpy as np

# The FMUs whose defaults the checks need when the scenario does not set the value.
WAVEFIELD_FMU = "WaveField"
PREDICTOR_FMU = "DSWP"
WATER_DEPTH_DEFAULT = 54.0        # the WaveField FMU's start value (wavefield_fmu.py)
KEYS = ("spectrum", "spectrum_time", "record")


@dataclass(frozen=True)
class MeasuredSea:
    """The sea a scenario reads from a file, and what the FMUs are given of it."""

    key: str                                  # "sea.spectrum" or "sea.record"
    data: Any                                 # measured.MeasuredSpectrum | record.RecordSea
    parameters: Dict[str, Any]                # WaveField FMU parameter -> value
    notes: List[str] = field(default_factory=list)

    def describe(self) -> str:
        return self.data.describe()

    def summary(self) -> dict:
        return {**self.data.summary(), "key": self.key, "line": self.describe()}


def _instances(data: Mapping[str, Any], fmu: str) -> List[Mapping[str, Any]]:
    """The ``parameters`` of every instance of ``fmu``."""
    return [spec.get("parameters") or {} for spec in (data.get("fmus") or {}).values()
            if isinstance(spec, Mapping) and spec.get("fmu") == fmu]


def _instance_value(data: Mapping[str, Any], fmu: str, name: str):
    """``name`` from the parameters of the first instance of ``fmu`` that sets it."""
    return next((p[name] for p in _instances(data, fmu) if p.get(name) is not None), None)


def load(data: Mapping[str, Any], base_dir: Path, start: float, stop: float, step: float,
         error) -> Optional[MeasuredSea]:
    """The scenario's measured sea (None when ``[sea]`` reads none); a bad file raises
    ``error`` (the scenario layer's ScenarioError) naming the key."""
    sea = data.get("sea") or {}
    given = [k for k in ("spectrum", "record") if k in sea]
    if not given:
        if "spectrum_time" in sea:
            raise error("sea.spectrum_time picks a spectrum of sea.spectrum, which is not given")
        return None
    if len(given) > 1:
        raise error("sea.spectrum and sea.record are alternatives: give one")
    key = given[0]
    for other in ("state", "scale_to_Hs"):
        if other in sea and not (other == "scale_to_Hs" and sea[other] is False):
            raise error(f"sea.{key} and sea.{other} cannot both be given: sea.{key} is the sea "
                        f"({'sea.state names a built-in one' if other == 'state' else 'a measured sea is taken as it is'})")
    if key == "record" and "spectrum_time" in sea:
        raise error("sea.spectrum_time picks a spectrum of sea.spectrum; sea.record is a time series")
    # (each key's type is checked by its declaration, orchestrator/keys.py)
    path = Path(sea[key]).expanduser()
    if not path.is_absolute():
        path = Path(base_dir) / path
    try:   # named relative to the working folder where it lies below it (messages, summary)
        path = path.resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        path = path.resolve()
    depth = (data.get("geometry") or {}).get("water_depth")
    if depth is None:
        depth = _instance_value(data, WAVEFIELD_FMU, "water_depth")
    depth = float(WATER_DEPTH_DEFAULT if depth is None else depth)

    from components.waves import measured, record, tables
    try:
        if key == "spectrum":
            got = measured.read_spectrum(path, sea.get("spectrum_time"), depth=depth, step=step,
                                         where="sea.spectrum:")
            from components.waves.spectrum import bin_widths
            return MeasuredSea("sea.spectrum", got, {
                "sea_state": "spectrum", "spectrum": tables.encode((got.f, got.S))},
                _band_notes(got.f, got.S * bin_widths(got.f), data, "spectrum's m0"))
        rec = record.read_record(path, where="sea.record:")
        span = stop - start
        sea_fit = record.fit_record(rec, depth=depth, run_start=start, run_span=span, step=step)
        if _instances(data, PREDICTOR_FMU):
            from components.dswp.predictor import RECORD_LENGTH_DEFAULT
            window = float(_instance_value(data, PREDICTOR_FMU, "record_length") or RECORD_LENGTH_DEFAULT)
            if sea_fit.span < window - 1e-9:
                raise error(f"sea.record: {path}: the record spans {sea_fit.span:g} s, shorter than the "
                            f"predictor's window of {window:g} s (the DSWP's record_length)")
    except tables.SeaDataError as exc:
        raise error(str(exc)) from None
    notes = _band_notes(sea_fit.frequency, 0.5 * sea_fit.amplitude ** 2, data, "record's variance")
    if sea_fit.span < span - 1e-9:
        notes.append(f"sea: the record spans {sea_fit.span:g} s of the {span:g} s run: its sea repeats "
                     f"itself after t = {start + sea_fit.span:g} s")
    if "seed" in sea:
        notes.append("sea: sea.seed does not apply to a record's sea (it is the record's, not drawn)")
    return MeasuredSea("sea.record", sea_fit, {
        "sea_state": "record",
        "record_sea": tables.encode((sea_fit.frequency, sea_fit.amplitude, sea_fit.phase))}, notes)


def _band_notes(f: np.ndarray, energy: np.ndarray, data: Mapping[str, Any], what: str) -> List[str]:
    """A note when part of the sea's ``energy`` (per component at ``f``) lies outside the DSWP's
    frequency band: the predictor does not see it, and what the band leaves out leaks into its
    fit (components/dswp/predictor.py)."""
    if not _instances(data, PREDICTOR_FMU):
        return []
    from components.dswp import predictor
    lo = _instance_value(data, PREDICTOR_FMU, "f_min") or predictor.F_MIN_DEFAULT
    hi = _instance_value(data, PREDICTOR_FMU, "f_max") or predictor.F_MAX_DEFAULT
    outside = float(energy[(f < lo) | (f > hi)].sum() / energy.sum())
    if outside > 1e-3:
        return [f"sea: {100.0 * outside:.1f} % of the {what} lies outside the DSWP's band "
                f"[{lo:g}, {hi:g}] Hz (f_min, f_max): the predictor does not see it"]
    return []
