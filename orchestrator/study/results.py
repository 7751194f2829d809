"""The runs of a study folder as the report reads them: the manifest (study.json), each run's
metrics from its summary.json, the loss-of-control verdict, and the names shared by the
report (:mod:`orchestrator.study.report`) and its figures (:mod:`orchestrator.study.figures`),
which both import this module and not each other."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from . import statistics as rs

DOFS = ("surge", "heave", "pitch")
DOF_UNIT = {"surge": "m", "heave": "m", "pitch": "deg"}
# metric -> (unit, description)
METRICS: Dict[str, Tuple[str, str]] = {
    "surge_rmse": ("m", "surge RMSE"),
    "heave_rmse": ("m", "heave RMSE"),
    "pitch_rmse": ("deg", "pitch RMSE"),
    "surge_max": ("m", "surge maximum error"),
    "heave_max": ("m", "heave maximum error"),
    "pitch_max": ("deg", "pitch maximum error"),
    "power": ("W", "mean thruster power"),
    "ratio_surge": ("W m", "power x surge RMSE"),
    "ratio_heave": ("W m", "power x heave RMSE"),
    "ratio_pitch": ("W rad", "power x pitch RMSE"),
    "ratio_position": ("W m", "power x position RMSE"),
}
# Reduction quantities of a comparison: name -> metric (reduction 100 (1 - c / b)).
REDUCED = {f"{d}_rmse": f"{d}_rmse" for d in DOFS} | {f"{d}_max": f"{d}_max" for d in DOFS}
# Columns of the last time-series row kept per run when present (NMPC solver counters).
FINAL_COLUMNS = {"fallbacks": "controller.stats.fallbacks", "overruns": "controller.stats.overruns"}
OK = ("ok", "reused")

# The paper's Section "Results" (NMPC against FF), with the wording they come from.
PAPER = {
    "rmse_min": {"surge": 47.0, "heave": 49.0, "pitch": 27.0},
    "rmse_avg_position": 51.0,
    "rmse_avg_attitude": 44.5,
    "rmse_pitch_W3": 58.0,
    "max_avg_position": 12.0,
    "max_avg_attitude": 46.0,
    "max_heave_W3": -5.0,
    "max_pitch_W3": 49.0,
    "ratio": {"W1": "0.4-0.5 W/m", "W2": "~0.2 W/m", "W3": "~0.2 W/m"},
}


@dataclass
class Run:
    key: str
    controller: str
    case: str
    seed_index: int
    sea_seed: int
    noise_seed: int
    status: str
    message: str
    folder: Path
    wall_s: Optional[float]
    values: Dict[str, float] = field(default_factory=dict)
    extra: Dict[str, float] = field(default_factory=dict)
    control: Dict[str, Any] = field(default_factory=dict)   # the loss-of-control verdict
    outcome: str = ""                                        # summary.json outcome (orchestrator.outcome)
    events: List[Dict[str, Any]] = field(default_factory=list)   # its events: kind, time

    @property
    def ok(self) -> bool:
        return self.status in OK and bool(self.values)


def run_values(metrics: Dict[str, Any]) -> Dict[str, float]:
    """The report's metrics of one run from its summary's ``metrics`` (module docstring)."""
    if not metrics or any(d not in metrics for d in DOFS):
        return {}
    v = {}
    for d in DOFS:
        scale = math.degrees(1.0) if d == "pitch" else 1.0
        v[f"{d}_rmse"] = metrics[d]["rmse"] * scale
        v[f"{d}_max"] = metrics[d]["max_error"] * scale
    if "power" in metrics:
        p = metrics["power"]["mean_W"]
        v["power"] = p
        for d in DOFS:
            v[f"ratio_{d}"] = p * metrics[d]["rmse"]
        v["ratio_position"] = p * math.hypot(metrics["surge"]["rmse"], metrics["heave"]["rmse"])
    return v


def _last_row(path: Path) -> Dict[str, float]:
    """The header and the last row of a CSV file, without reading the whole file."""
    try:
        with open(path, "rb") as f:
            header = f.readline().decode().strip().split(",")
            f.seek(0, 2)
            size = f.tell()
            f.seek(max(0, size - 65536))
            last = f.read().decode().strip().splitlines()[-1].split(",")
    except (OSError, IndexError):
        return {}
    if len(last) != len(header):
        return {}
    return {h: float(x) for h, x in zip(header, last)}


def _control_verdict(path: Path, experiment: Dict[str, Any]) -> Dict[str, Any]:
    """Loss-of-control verdict over the mission window from the recorded pose and reference."""
    from ..outcome import loss_of_control

    pose = ("vehicle.eta.x", "vehicle.eta.depth", "vehicle.eta.theta")
    ref = ("reference.x_ref.x", "reference.x_ref.depth", "reference.x_ref.theta")
    try:
        with open(path) as f:
            header = f.readline().strip().split(",")
        cols = [header.index(c) for c in ("time",) + pose + ref]
        data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=cols, ndmin=2)
    except (OSError, ValueError):
        return {}
    tol = 1e-6 * experiment.get("step", 0.1)
    m = (data[:, 0] >= experiment.get("warmup", -math.inf) - tol) & (data[:, 0] <= experiment.get("stop", math.inf) + tol)
    if not m.any():
        return {}
    return loss_of_control(data[m, 0], data[m, 1:4], data[m, 4:7])


def load_runs(out_dir) -> Tuple[Dict[str, Any], List[Run]]:
    """The study manifest and every run with its metrics."""
    out_dir = Path(out_dir)
    manifest = json.loads((out_dir / "study.json").read_text())
    runs = []
    for r in manifest["runs"]:
        folder = out_dir / r["folder"]
        run = Run(r["key"], r["controller"], r["case"], r["seed_index"], r["sea_seed"], r["noise_seed"],
                  r["status"], r.get("message") or "", folder, r.get("wall_s"))
        try:
            summary = json.loads((folder / "summary.json").read_text())
        except (OSError, ValueError):
            summary = None
        if summary is not None:
            if run.status in OK and summary.get("status") != "ok":
                run.status, run.message = summary.get("status", "failed"), summary.get("message", "")
            if run.status in OK:
                run.values = run_values(summary.get("metrics") or {})
                if not run.values:
                    run.status, run.message = "no metrics", "the summary has no tracking metrics"
            if run.wall_s is None:
                run.wall_s = (summary.get("wall_time") or {}).get("total")
        elif run.status in OK:
            run.status, run.message = "missing", f"no summary.json in {folder}"
        last = _last_row(folder / "timeseries.csv") if run.status in OK else {}
        run.extra = {k: last[c] for k, c in FINAL_COLUMNS.items() if c in last}
        if summary is not None:
            run.outcome = summary.get("outcome") or ""
            run.events = list(summary.get("events") or [])
        if run.ok and summary is not None:
            # The run's own verdict (summary.json metrics.loss_of_control); recomputed from the
            # time series only for a folder written before the summary carried it.
            run.control = ((summary.get("metrics") or {}).get("loss_of_control")
                           or _control_verdict(folder / "timeseries.csv", summary.get("experiment", {})))
        runs.append(run)
    return manifest, runs


def find(rows, **keys) -> Optional[Dict[str, Any]]:
    for r in rows:
        if all(r.get(k) == v for k, v in keys.items()):
            return r
    return None


# What a study folder ran of its file, and the report's warnings about its reach.
# Below this many seeds the report warns that its intervals are wide (t(0.975, 3) = 3.2
# standard errors at 4 seeds, 12.7 at 2, against 2.0 at 30).
FEW_SEEDS = 5


def subset_note(manifest: Dict[str, Any]) -> Optional[str]:
    """What the study ran of its file when the command selected fewer controllers, cases or
    seeds than the file's [study] table (study.json's "study" is that table): e.g.
    "controllers cpd, ff of cpd, ff, nmpc; 2 of 30 seeds"; None for the whole study."""
    table = manifest.get("study")
    if not isinstance(table, dict) or not table:
        return None
    parts = []
    ran, full = list(manifest["controllers"]), list(table.get("controllers") or {})
    if full and len(ran) < len(full):
        parts.append(f"controllers {', '.join(ran)} of {', '.join(full)}")
    ran, full = list(manifest["cases"]), list(table.get("cases") or [])
    if full and len(ran) < len(full):
        parts.append(f"cases {', '.join(ran)} of {', '.join(full)}")
    ran, full = manifest["seeds"], table.get("seeds", 1)
    if isinstance(full, int) and ran < full:
        parts.append(f"{ran} of {full} seeds")
    return "; ".join(parts) or None


def warnings(manifest: Dict[str, Any]) -> List[str]:
    """The report's warnings about its own reach (shown at the top of report.md and in the
    figures)."""
    M = manifest["seeds"]
    if M >= FEW_SEEDS:
        return []
    if M < 2:
        return [f"one seed: no confidence interval; the values are a single run's (at least {FEW_SEEDS} "
                f"seeds for intervals worth reading)"]
    return [f"only {M} seeds: the 95 % intervals are wide (half-width {rs.t_quantile(M):.3g} standard errors, "
            f"against {rs.t_quantile(30):.3g} with 30 seeds); run at least {FEW_SEEDS} seeds (--seeds) before "
            f"reading differences from them"]


def figure_title(manifest: Dict[str, Any]) -> str:
    """The study figures' title: the study, its seeds, the subset and the few-seed warning."""
    subset = subset_note(manifest)
    title = f"Study {manifest['name']}, M = {manifest['seeds']} seed{'s' if manifest['seeds'] != 1 else ''}"
    if subset:
        title += f" (subset: {subset})"
    if manifest["seeds"] < FEW_SEEDS:
        title += ("\nfewer than %d seeds: the intervals are wide" % FEW_SEEDS if manifest["seeds"] > 1
                  else "\none seed: no intervals")
    return title
