"""``python -m orchestrator compare RUN_DIR... [--csv FILE] [--figure FILE]``: finished runs
side by side, the first one the reference.

Per run: its outcome (completed, a tumble or a breach with its time, lost control, or how it
failed), the RMSE and maximum error per DoF (surge, heave, pitch in degrees) and the mean
thruster electrical power, each with its change against the first run in % (100 (v / v_1 -
1), negative: smaller). The numbers are the runs' own (summary.json's metrics, computed by
the master over the mission window: orchestrator/observers.py), so they are those the run
command printed. ``--csv`` writes the table, ``--figure`` an overlay of the runs' errors per
DoF over the mission window.

Runs are compared over the same mission window only: runs whose windows [warmup, stop]
differ are refused, naming both (exit status 2, as for a folder that is not a finished run).
"""
from __future__ import annotations

import csv
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

# (key, heading, unit, where in summary.json's metrics)
QUANTITIES: Tuple[Tuple[str, str, str, Tuple[str, str]], ...] = (
    ("surge_rmse", "surge RMSE", "m", ("surge", "rmse")),
    ("heave_rmse", "heave RMSE", "m", ("heave", "rmse")),
    ("pitch_rmse", "pitch RMSE", "deg", ("pitch", "rmse_deg")),
    ("surge_max", "surge max", "m", ("surge", "max_error")),
    ("heave_max", "heave max", "m", ("heave", "max_error")),
    ("pitch_max", "pitch max", "deg", ("pitch", "max_error_deg")),
    ("power", "power", "W", ("power", "mean_W")),
)


class CompareError(ValueError):
    """Runs that cannot be compared (not a run's folder, different mission windows)."""


@dataclass
class RunSummary:
    folder: Path
    summary: Dict[str, Any]

    @property
    def name(self) -> str:
        return self.summary.get("name") or self.folder.name

    @property
    def window(self) -> Optional[Tuple[float, float]]:
        w = (self.summary.get("metrics") or {}).get("window")
        if w is None:
            e = self.summary.get("experiment") or {}
            w = [e.get("warmup"), e.get("stop")] if e else None
        return (float(w[0]), float(w[1])) if w and None not in w else None

    def value(self, key: str) -> Optional[float]:
        where = dict((q[0], q[3]) for q in QUANTITIES)[key]
        v = ((self.summary.get("metrics") or {}).get(where[0]) or {}).get(where[1])
        return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None

    def outcome(self) -> str:
        """completed / tumble at t / breach at t / lost control at t / failed at t: why."""
        s = self.summary
        status = s.get("status")
        if status != "ok":
            at = f" at {s['failed_time']:g} s" if isinstance(s.get("failed_time"), (int, float)) else ""
            return f"{status}{at}"
        events = s.get("events") or []
        text = s.get("outcome") or "completed"
        if events and isinstance(events[0].get("time"), (int, float)):
            text = f"{events[0].get('kind', text)} at {events[0]['time']:g} s"
        lost = (s.get("metrics") or {}).get("loss_of_control") or {}
        if lost.get("lost_control"):
            at = f" at {lost['time']:g} s" if isinstance(lost.get("time"), (int, float)) else ""
            text += f", lost control{at}"
        return text


def load(folder) -> RunSummary:
    from .figures import RunFolderError, read_summary   # (matplotlib only when comparing)

    folder = Path(folder)
    try:
        summary = read_summary(folder)
    except RunFolderError as exc:
        raise CompareError(str(exc)) from None
    if summary.get("status") == "running":
        raise CompareError(f"{folder}: the run has not finished (or was killed): summary.json says running")
    return RunSummary(folder, summary)


def check_windows(runs: Sequence[RunSummary]) -> None:
    """The same mission window for every run, else :class:`CompareError` naming both."""
    first = runs[0]
    for other in runs[1:]:
        if first.window is None or other.window is None or not all(
                math.isclose(a, b, rel_tol=0.0, abs_tol=1e-9) for a, b in zip(first.window, other.window)):
            def text(r):
                return f"[{r.window[0]:g}, {r.window[1]:g}] s" if r.window else "no mission window"
            raise CompareError(f"the mission windows differ: {first.name} ({first.folder}) has {text(first)} and "
                               f"{other.name} ({other.folder}) {text(other)}; runs are compared over the same "
                               f"window only")


def change(value: Optional[float], reference: Optional[float]) -> Optional[float]:
    """100 (value / reference - 1) in %, None when either is missing or the reference is 0."""
    if value is None or reference is None or reference == 0.0:
        return None
    return 100.0 * (value / reference - 1.0)


def table(runs: Sequence[RunSummary]) -> List[Dict[str, Any]]:
    """One row per run: name, folder, status, outcome, and each quantity with its change."""
    rows = []
    for r in runs:
        row: Dict[str, Any] = {"run": r.name, "folder": str(r.folder), "status": r.summary.get("status"),
                               "outcome": r.outcome()}
        for key, _, unit, _ in QUANTITIES:
            v = r.value(key)
            row[f"{key}_{unit}"] = v
            row[f"{key}_change_pct"] = None if r is runs[0] else change(v, runs[0].value(key))
        rows.append(row)
    return rows


def _cell(value: Optional[float], pct: Optional[float], first: bool) -> str:
    if value is None:
        return "-"
    text = f"{value:.4g}"
    if not first:
        text += f" ({pct:+.1f} %)" if pct is not None else " (-)"
    return text


def text_lines(runs: Sequence[RunSummary], rows: Sequence[Dict[str, Any]]) -> List[str]:
    w = runs[0].window
    head = ["run", "outcome"] + [f"{h} ({u})" for _, h, u, _ in QUANTITIES]
    body = [[row["run"], row["outcome"]] + [_cell(row[f"{k}_{u}"], row[f"{k}_change_pct"], i == 0)
                                          for k, _, u, _ in QUANTITIES]
            for i, row in enumerate(rows)]
    widths = [max(len(r[c]) for r in body + [head]) for c in range(len(head))]
    out = [f"mission window [{w[0]:g}, {w[1]:g}] s; changes against {runs[0].name}" if w else "",
           "  ".join(h.ljust(n) for h, n in zip(head, widths)).rstrip()]
    out += ["  ".join(c.ljust(n) for c, n in zip(r, widths)).rstrip() for r in body]
    return out


def write_csv(path: Path, rows: Sequence[Dict[str, Any]]) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(list(rows[0]))
        for row in rows:
            w.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v) for v in row.values()])
    return path


def overlay(runs: Sequence[RunSummary], path: Path) -> Path:
    """The runs' errors eta - x_ref per DoF over the mission window, one colour per run."""
    import numpy as np
    from matplotlib.figure import Figure

    from . import figures

    data = [figures.load(r.folder) for r in runs]
    fig = Figure(figsize=(8.0, 7.0))
    fig.suptitle("Tracking error per DoF: " + ", ".join(d.name for d in data)
                 + f"\nmission window [{runs[0].window[0]:g}, {runs[0].window[1]:g}] s", fontsize=9)
    axes = fig.subplots(3, 1, sharex=True)
    for i, d in enumerate(data):
        pose, ref = d.role("pose"), d.role("reference")
        if pose is None or ref is None:
            continue
        m = d.window()
        err = (pose - ref)[m]
        for j, ax in enumerate(axes):
            e = np.degrees(err[:, j]) if j == 2 else err[:, j]
            ax.plot(d.times[m], e, lw=0.8, color=f"C{i}", alpha=0.85, label=figures.run_title(d))
    for ax, label in zip(axes, ("surge error (m)", "heave error (m)", "pitch error (deg)")):
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("t (s)")
    return figures.save(fig, Path(path))


def cmd_compare(args) -> int:
    try:
        runs = [load(f) for f in args.runs]
        check_windows(runs)
    except CompareError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rows = table(runs)
    for line in text_lines(runs, rows):
        print(line)
    try:
        if args.csv is not None:
            print(f"table in {write_csv(args.csv, rows)}")
        if args.figure is not None:
            print(f"figure in {overlay(runs, args.figure)}")
    except OSError as exc:
        print(f"error: cannot write {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("compare", help="finished runs side by side: RMSE, max error, power, outcome")
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR", help="results folders; the first is the reference")
    p.add_argument("--csv", type=Path, default=None, help="write the table as CSV")
    p.add_argument("--figure", type=Path, default=None, help="write an overlay of the errors per DoF (PNG)")
    p.set_defaults(func=cmd_compare)
