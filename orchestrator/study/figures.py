"""Figures of a study report, like the paper's (PNG, matplotlib's Agg canvas):

* ``trajectory.png``: Fig. `traj_spacial`, the x-depth trajectory of every controller against
  the reference in one case (default W1), seed 0;
* ``time_history.png``: Fig. `traj_time_history`, over a segment of one case (default W2),
  seed 0: (a) the wave elevation above the vehicle, (b)-(d) the error per DoF of every
  controller;
* ``tracking_bars.png``: Fig. `traj_rmse`, RMSE and maximum error per DoF and case;
* ``power_bars.png``: Fig. `traj_power`, (a) the mean power and (b)-(c) the power relative to
  the normalised RMSE (P RMSE, :mod:`orchestrator.study.report`), per case;
* ``reductions.png``: the paired RMSE reductions of every comparison per DoF and case, with
  the paper's smallest NMPC-against-FF reductions for reference (axis from -150 % to 100 %,
  a lower mean labelled with its value).

Bars are means over the seeds with their 95 % confidence intervals as error bars, stopped at
zero for the quantities that cannot be negative; every figure is titled with the study, its
seeds, a subset run (fewer controllers, cases or seeds than the file) and, below 5 seeds, a
warning that the intervals are wide.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .results import DOFS, FEW_SEEDS, PAPER, Run, figure_title, find as _find

POSE = ("vehicle.eta.x", "vehicle.eta.depth", "vehicle.eta.theta")
REF = ("reference.x_ref.x", "reference.x_ref.depth", "reference.x_ref.theta")
ZETA = ("waves.zeta_vehicle.value", "waves.zeta_buoy.value")
# Reductions are at most 100 %; the axis stops at this floor (a lower bar is labelled with its value).
REDUCTION_FLOOR = -150.0


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def read_timeseries(path: Path) -> Dict[str, np.ndarray]:
    """Columns of a run's ``timeseries.csv`` by name."""
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h: data[:, i] for i, h in enumerate(header)}


def _window(run: Run):
    import json

    e = json.loads((run.folder / "summary.json").read_text())["experiment"]
    return float(e["warmup"]), float(e["stop"])


def _first_ok(runs: Sequence[Run], controller: str, case: str) -> Optional[Run]:
    ok = sorted((r for r in runs if r.ok and r.controller == controller and r.case == case),
                key=lambda r: r.seed_index)
    return ok[0] if ok else None


def trajectory(out_dir: Path, manifest, runs, case: str) -> Optional[Path]:
    fig = Figure(figsize=(6.5, 5.5))
    ax = fig.add_subplot()
    drawn_ref = False
    seeds = set()
    for i, (ctrl, spec) in enumerate(manifest["controllers"].items()):
        run = _first_ok(runs, ctrl, case)
        if run is None:
            continue
        ts = read_timeseries(run.folder / "timeseries.csv")
        if not all(c in ts for c in POSE + REF):
            continue
        w0, w1 = _window(run)
        m = (ts["time"] >= w0 - 1e-9) & (ts["time"] <= w1 + 1e-9)
        if not drawn_ref:
            ax.plot(ts[REF[0]][m], ts[REF[1]][m], "k--", lw=1.4, label="reference", zorder=5)
            drawn_ref = True
        ax.plot(ts[POSE[0]][m], ts[POSE[1]][m], color=f"C{i}", lw=0.8, label=spec["label"])
        seeds.add(run.seed_index)
    if not drawn_ref:
        return None
    ax.invert_yaxis()
    ax.set_xlabel("x from the buoy (m)")
    ax.set_ylabel("depth (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"Trajectory tracking, case {case} (seed {', '.join(map(str, sorted(seeds)))})")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    _title(fig, manifest)
    fig.tight_layout()
    return _save(fig, out_dir / "trajectory.png")


def time_history(out_dir: Path, manifest, runs, case: str, segment: Optional[Sequence[float]]) -> Optional[Path]:
    series = []
    for i, (ctrl, spec) in enumerate(manifest["controllers"].items()):
        run = _first_ok(runs, ctrl, case)
        if run is None:
            continue
        ts = read_timeseries(run.folder / "timeseries.csv")
        if all(c in ts for c in POSE + REF):
            series.append((i, spec["label"], run, ts))
    if not series:
        return None
    w0, w1 = _window(series[0][2])
    t0, t1 = (segment if segment else (w0, min(w1, w0 + 100.0)))
    fig = Figure(figsize=(8.0, 8.0))
    axes = fig.subplots(4, 1, sharex=True)
    ts0 = series[0][3]
    zeta = next((c for c in ZETA if c in ts0), None)
    m0 = (ts0["time"] >= t0 - 1e-9) & (ts0["time"] <= t1 + 1e-9)
    if zeta:
        axes[0].plot(ts0["time"][m0], ts0[zeta][m0], "C7", lw=0.9)
        where = "above the vehicle" if "vehicle" in zeta else "at the buoy"
        axes[0].set_ylabel("zeta (m)")
        axes[0].set_title(f"(a) wave elevation {where}, case {case} ({series[0][1]} run)", fontsize=9, loc="left")
    labels = ("(b) surge error (m)", "(c) heave error (m)", "(d) pitch error (deg)")
    for i, label, run, ts in series:
        m = (ts["time"] >= t0 - 1e-9) & (ts["time"] <= t1 + 1e-9)
        for d, ax in enumerate(axes[1:]):
            e = ts[POSE[d]][m] - ts[REF[d]][m]
            ax.plot(ts["time"][m], np.degrees(e) if d == 2 else e, color=f"C{i}", lw=0.8, label=label)
    for ax, label in zip(axes[1:], labels):
        ax.set_ylabel(label.split(" ", 1)[1].replace(" error", ""))
        ax.set_title(label, fontsize=9, loc="left")
        ax.axhline(0.0, color="k", lw=0.5)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[1].legend(loc="upper right", fontsize=8, ncol=len(series))
    axes[-1].set_xlabel("t (s)")
    _title(fig, manifest)
    fig.tight_layout()
    return _save(fig, out_dir / "time_history.png")


def _bars(ax, manifest, results, metric: str, title: str, ylabel: str) -> None:
    cases = manifest["cases"]
    ctrls = list(manifest["controllers"])
    width = 0.8 / max(len(ctrls), 1)
    x = np.arange(len(cases))
    for j, ctrl in enumerate(ctrls):
        means, halves = [], []
        for case in cases:
            r = _find(results, controller=ctrl, case=case, metric=metric)
            means.append(r["mean"] if r and r["mean"] is not None else math.nan)
            h = r["half"] if r else None
            halves.append(h if h is not None and math.isfinite(h) else 0.0)
        ax.bar(x + (j - (len(ctrls) - 1) / 2) * width, means, width, yerr=nonnegative_errors(means, halves),
               capsize=2, color=f"C{j}", label=manifest["controllers"][ctrl]["label"])
    ax.set_xticks(x, cases)
    ax.set_title(title, fontsize=9, loc="left")
    ax.set_ylabel(ylabel, fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)


def nonnegative_errors(means: Sequence[float], halves: Sequence[float]) -> np.ndarray:
    """Error bars (2, n: below, above) of mean +- half for a quantity that cannot be negative
    (an RMSE, an error, a power): the bar below stops at zero, where a symmetric Student t
    interval of few seeds would reach below it."""
    means, halves = np.asarray(means, dtype=float), np.asarray(halves, dtype=float)
    below = np.minimum(halves, np.where(np.isfinite(means), np.maximum(means, 0.0), 0.0))
    return np.vstack([below, halves])


def _title(fig: Figure, manifest) -> None:
    """The study, its seeds, a subset and the few-seed warning above the figure."""
    fig.suptitle(figure_title(manifest), fontsize=9, color="C3" if manifest["seeds"] < FEW_SEEDS else "k")


def tracking_bars(out_dir: Path, manifest, analysis) -> Path:
    fig = Figure(figsize=(9.0, 8.0))
    axes = fig.subplots(3, 2)
    tags = iter("abcdef")
    for d, dof in enumerate(DOFS):
        unit = "deg" if dof == "pitch" else "m"
        _bars(axes[d, 0], manifest, analysis["results"], f"{dof}_rmse", f"({next(tags)}) {dof} RMSE", unit)
        _bars(axes[d, 1], manifest, analysis["results"], f"{dof}_max", f"({next(tags)}) {dof} maximum error", unit)
    axes[0, 0].legend(fontsize=8)
    _title(fig, manifest)
    fig.tight_layout()
    return _save(fig, out_dir / "tracking_bars.png")


def power_bars(out_dir: Path, manifest, analysis) -> Path:
    fig = Figure(figsize=(11.0, 3.8))
    axes = fig.subplots(1, 3)
    _bars(axes[0], manifest, analysis["results"], "power", "(a) mean thruster power", "W")
    _bars(axes[1], manifest, analysis["results"], "ratio_position", "(b) power x position RMSE", "W m")
    _bars(axes[2], manifest, analysis["results"], "ratio_pitch", "(c) power x pitch RMSE", "W rad")
    axes[0].legend(fontsize=8)
    _title(fig, manifest)
    fig.tight_layout()
    return _save(fig, out_dir / "power_bars.png")


def reduction_bars(out_dir: Path, manifest, analysis) -> Optional[Path]:
    comps = manifest["compare"]
    if not comps:
        return None
    cases = list(manifest["cases"]) + ["average"]
    fig = Figure(figsize=(10.0, 8.0))
    axes = fig.subplots(3, 1, sharex=True)
    width = 0.8 / len(comps)
    x = np.arange(len(cases))
    for d, (dof, ax) in enumerate(zip(DOFS, axes)):
        for j, comp in enumerate(comps):
            means, halves = [], []
            for case in cases:
                r = _find(analysis["reductions"], candidate=comp["candidate"], baseline=comp["baseline"], case=case,
                          quantity=f"{dof}_rmse")
                means.append(r["mean"] if r and r["mean"] is not None else math.nan)
                h = r["half"] if r else None
                halves.append(h if h is not None and math.isfinite(h) else 0.0)
            xs = x + (j - (len(comps) - 1) / 2) * width
            ax.bar(xs, means, width, yerr=halves, capsize=2, color=f"C{j}", label=comp["label"])
            for xi, m in zip(xs, means):   # a bar below the axis range: its value at the edge
                if math.isfinite(m) and m < REDUCTION_FLOOR:
                    ax.annotate(f"{m:.0f}", (xi, REDUCTION_FLOOR), xytext=(0, 2), textcoords="offset points",
                                ha="center", va="bottom", fontsize=6, rotation=90)
        ax.set_ylim(REDUCTION_FLOOR, 105.0)
        if any(c["candidate"] == "nmpc" and c["baseline"] == "ff" for c in comps):
            ax.axhline(PAPER["rmse_min"][dof], color="k", ls="--", lw=1.0,
                       label="paper: NMPC vs FF, at least" if d == 0 else None)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel("RMSE reduction (%)", fontsize=8)
        ax.set_title(f"({'abc'[d]}) {dof}", fontsize=9, loc="left")
        ax.grid(True, axis="y", alpha=0.3)
    axes[-1].set_xticks(x, cases)
    axes[0].legend(fontsize=7, ncol=2)
    _title(fig, manifest)
    fig.tight_layout()
    return _save(fig, out_dir / "reductions.png")


def write_all(out_dir, manifest: Dict[str, Any], runs: Sequence[Run], analysis) -> List[Path]:
    """Every figure the study's runs allow, into ``out_dir``."""
    out_dir = Path(out_dir)
    cases = manifest["cases"]
    figures = manifest.get("figures") or {}
    traj_case = figures.get("trajectory_case", cases[0])
    hist_case = figures.get("time_history_case", cases[1] if len(cases) > 1 else cases[0])
    out = [trajectory(out_dir, manifest, runs, traj_case),
           time_history(out_dir, manifest, runs, hist_case, figures.get("segment")),
           tracking_bars(out_dir, manifest, analysis), power_bars(out_dir, manifest, analysis),
           reduction_bars(out_dir, manifest, analysis)]
    return [p for p in out if p is not None]
