"""Figures of a finished run, drawn from its folder (``timeseries.csv`` and ``summary.json``),
as PNG files (matplotlib's Agg canvas, no global backend change). The run command draws them
when its run ends and ``python -m orchestrator plot RUN_DIR`` redraws them (one
implementation: both read the folder).

=================  ==========================================================================
``trajectory.png``  the true pose against the reference in the x-depth plane (the paper's Fig.
                    `traj_spacial`), mission window
``errors.png``      the error eta - x_ref per DoF over time (Fig. `traj_time_history`), pitch in
                    degrees, with each RMSE
``thrust.png``      the generalised control mu per DoF and the thrusters' electrical power
                    (:mod:`orchestrator.power`), with its mean over the window
``waves.png``       the surface elevation at the buoy and above the vehicle
``preview.png``     the DSWP's predicted wave load (and elevation) against the truth at 0, 1
                    and 2 s look-ahead, for the rows the run recorded (below)
=================  ==========================================================================

Every figure is titled with the run's name, sea, controller and seeds (:func:`run_title`).
A figure whose variables were not recorded is skipped with a note saying what it needs.

The preview at look-ahead L = j dt is row j of the DSWP's ``tau_pred`` (``zeta_pred``)
output, made at t_k for t_k + j dt with the pose held at the estimate; the truth is the wave
load the vehicle received (the source of its ``tau_E`` input, the WaveField's) and the
elevation above it (``zeta_vehicle``) recorded at t_k + j dt. Today's scenarios record row 0
only; rows 10 and 20 (1 and 2 s at dt = 0.1 s) are recorded with ``python -m orchestrator
run SCENARIO --record "dswp.tau_pred[10]" --record "dswp.tau_pred[20]"`` (which leaves the
scenario file and its other columns as they are). The error measure is docs/prediction.md's:
the RMS error over the mission window divided by the standard deviation of the truth.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from . import power
from .scenario import DEFAULT_ROLES

DOFS = ("surge", "heave", "pitch")
NAMES = ("trajectory.png", "errors.png", "thrust.png", "waves.png", "preview.png")
LOOKAHEADS = (0.0, 1.0, 2.0)          # s, the preview figure's look-aheads
LOADS = (("X", "X_E (N)"), ("Z", "Z_E (N)"), ("M", "M_E (N m)"))
PREVIEW_SEGMENT = 30.0               # s of the window the preview's time traces show
# A communication point t_k counts as inside [warmup, stop] within this fraction of a step.
_GRID_TOL = 1e-6
_DPI = 110
# A recorded preview row: <instance>.tau_pred[j].X or <instance>.zeta_pred[j].value.
_ROW = re.compile(r"^(?P<inst>[^.]+)\.(?P<port>tau_pred|zeta_pred)\[(?P<row>\d+)\]\.(?P<label>\w+)$")


class RunFolderError(ValueError):
    """The folder is not a run's results folder (no summary.json or no time series)."""


@dataclass
class RunData:
    """A run's results folder as the figures and ``compare`` read it."""

    folder: Path
    summary: dict
    columns: Dict[str, np.ndarray]            # "time" and every recorded column, by name
    notes: List[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.summary.get("name") or self.folder.name

    @property
    def times(self) -> np.ndarray:
        return self.columns["time"]

    @property
    def experiment(self) -> dict:
        return self.summary.get("experiment") or {}

    @property
    def window_bounds(self) -> Tuple[float, float]:
        e = self.experiment
        return float(e.get("warmup", e.get("start", 0.0))), float(e.get("stop", math.inf))

    def window(self) -> np.ndarray:
        """Boolean mask of the recorded points in the mission window [warmup, stop]."""
        w0, w1 = self.window_bounds
        tol = _GRID_TOL * float(self.experiment.get("step", 0.1))
        return (self.times >= w0 - tol) & (self.times <= w1 + tol)

    def held(self) -> np.ndarray:
        """The window's points before stop: each control sample is held over [t_k, t_k + h)."""
        tol = _GRID_TOL * float(self.experiment.get("step", 0.1))
        return self.window() & (self.times < self.window_bounds[1] - tol)

    def role_ref(self, role: str) -> str:
        metrics = (self.summary.get("scenario") or {}).get("metrics") or {}
        return metrics.get(role, DEFAULT_ROLES.get(role, ""))

    def block(self, ref: str) -> Optional[np.ndarray]:
        """The recorded columns ``ref`` names (one variable, or the block ``ref.*`` /
        ``ref[...]`` in recorded order: the master's reading, orchestrator.system), shape
        (rows, n); None when none was recorded."""
        if ref in self.columns and ref != "time":
            return self.columns[ref][:, None]
        names = [n for n in self.columns if n.startswith(ref + ".") or n.startswith(ref + "[")]
        return np.column_stack([self.columns[n] for n in names]) if names else None

    def role(self, role: str) -> Optional[np.ndarray]:
        data = self.block(self.role_ref(role))
        return data if data is not None and data.shape[1] == 3 else None

    def instance(self, role: str) -> str:
        return self.role_ref(role).split(".", 1)[0]


def wanted(summary: dict, header: Sequence[str]) -> List[str]:
    """The columns the figures and ``compare`` read: time, the metrics roles' blocks, the
    wave elevations and loads, and the preview rows at :data:`LOOKAHEADS` (a run that
    recorded every output has hundreds of horizon columns it need not parse)."""
    scenario = summary.get("scenario") or {}
    roles = {**DEFAULT_ROLES, **(scenario.get("metrics") or {})}
    prefixes = tuple(p for ref in roles.values() for p in (ref + ".", ref + "[")) + ("waves.tau_E.",)
    exact = set(roles.values()) | {"time"}
    vehicle = roles["pose"].split(".", 1)[0]
    for c in scenario.get("connections") or []:
        if c.get("to") == f"{vehicle}.tau_E":
            prefixes += (c.get("from", "") + ".",)
    out = []
    for name in header:
        m = _ROW.match(name)
        if m:
            params = ((summary.get("fmus") or {}).get(m["inst"]) or {}).get("parameters") or {}
            dt = float(params.get("dt", (summary.get("experiment") or {}).get("step", 0.1)))
            if any(abs(int(m["row"]) * dt - L) < 1e-9 for L in LOOKAHEADS):
                out.append(name)
        elif name in exact or name.startswith(prefixes) or ".zeta_buoy" in name or ".zeta_vehicle" in name:
            out.append(name)
    return out


def _read_columns(path: Path, summary: dict) -> Dict[str, np.ndarray]:
    with open(path) as f:
        header = f.readline().strip().split(",")
        empty = not f.readline().strip()
    if header == [""]:
        raise RunFolderError(f"{path} is empty")
    names = wanted(summary, header)
    if empty:
        return {h: np.zeros(0) for h in names}
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, usecols=[header.index(h) for h in names])
    return {h: data[:, i] for i, h in enumerate(names)}


def read_summary(folder: Path) -> dict:
    """A run folder's summary.json; :class:`RunFolderError` for a study folder, a folder
    without one, or one that cannot be read."""
    if (folder / "study.json").is_file():
        raise RunFolderError(f"{folder} is a study folder: its figures and tables are the report's "
                             f"(python -m orchestrator.report {folder}); a run is one of {folder / 'runs'}/*")
    try:
        return json.loads((folder / "summary.json").read_text())
    except FileNotFoundError:
        raise RunFolderError(f"{folder} is not a run's results folder (no summary.json)") from None
    except (OSError, ValueError) as exc:
        raise RunFolderError(f"{folder / 'summary.json'} cannot be read: {exc}") from None


def load(folder) -> RunData:
    """The run in ``folder``: its summary and its time series (``timeseries.csv``, or the
    partial file a failed or killed run left, as the summary names it)."""
    folder = Path(folder)
    summary = read_summary(folder)
    notes = []
    named = (summary.get("files") or {}).get("timeseries") or "timeseries.csv"
    for candidate in dict.fromkeys((named, "timeseries.csv", "timeseries.partial.csv")):
        path = folder / candidate
        if path.is_file():
            if candidate != "timeseries.csv":
                notes.append(f"{candidate}: the run did not finish ({summary.get('status')}); drawn up to its "
                             f"last row")
            try:
                columns = _read_columns(path, summary)
            except (OSError, ValueError) as exc:
                raise RunFolderError(f"{path} cannot be read: {exc}") from None
            if "time" not in columns:
                raise RunFolderError(f"{path} has no time column")
            return RunData(folder, summary, columns, notes)
    raise RunFolderError(f"{folder} has no time series (timeseries.csv)")


# ---------------------------------------------------------------------------- titles
def _sea_text(scenario: dict) -> str:
    sea = scenario.get("sea") or {}
    for key in ("state", "spectrum", "record"):
        if sea.get(key) is not None:
            value = sea[key]
            return f"sea {value}" if key == "state" else f"sea {key} {Path(str(value)).name}"
    return "calm sea"


def controller_name(run: RunData) -> str:
    """The controller FMU's model identifier (the control role's instance), else its name."""
    inst = run.instance("control")
    fmu = (run.summary.get("fmus") or {}).get(inst) or {}
    name = fmu.get("model_identifier") or fmu.get("fmu") or inst
    params = fmu.get("parameters") or {}
    if params.get("solver") and params["solver"] != "ipopt":
        name += f" ({params['solver']})"
    return name


def seeds_text(run: RunData) -> str:
    seeds = run.summary.get("seeds") or {}
    parts = [f"{k.split('.')[0]} {v}" for k, v in seeds.items() if v is not None]
    return "seeds " + ", ".join(parts) if parts else "no seeds"


def run_title(run: RunData) -> str:
    """``name: sea W1, NMPC, seeds sea 1, noise 2``: what every figure of the run says."""
    return f"{run.name}: {_sea_text(run.summary.get('scenario') or {})}, {controller_name(run)}, {seeds_text(run)}"


# ---------------------------------------------------------------------------- figures
def _figure(run: RunData, size, what: str) -> Figure:
    fig = Figure(figsize=size)
    fig.suptitle(f"{what}\n{run_title(run)}", fontsize=9)
    return fig


def save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    return path


def _window_text(run: RunData) -> str:
    w0, w1 = run.window_bounds
    return f"t in [{w0:g}, {w1:g}] s"


def trajectory(run: RunData, path) -> Optional[Path]:
    pose, ref = run.role("pose"), run.role("reference")
    mask = run.window()
    if pose is None or ref is None or not mask.any():
        return None
    fig = _figure(run, (6.0, 5.4), f"Trajectory, {_window_text(run)}")
    ax = fig.add_subplot()
    ax.plot(ref[mask, 0], ref[mask, 1], "k--", lw=1.2, label="reference")
    ax.plot(pose[mask, 0], pose[mask, 1], "C0", lw=0.9, label="vehicle (true pose)")
    ax.invert_yaxis()   # depth positive down
    ax.set_xlabel("x (m)")
    ax.set_ylabel("depth (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return save(fig, Path(path))


def errors(run: RunData, path) -> Optional[Path]:
    """Error eta - x_ref per DoF over the mission window (pitch in degrees)."""
    pose, ref = run.role("pose"), run.role("reference")
    mask = run.window()
    if pose is None or ref is None or not mask.any():
        return None
    t = run.times[mask]
    err = (pose - ref)[mask]
    fig = _figure(run, (7.0, 6.4), f"Tracking error per DoF, {_window_text(run)}")
    axes = fig.subplots(3, 1, sharex=True)
    for i, (ax, dof, label, unit) in enumerate(zip(axes, DOFS, ("x error (m)", "depth error (m)",
                                                                 "pitch error (deg)"), ("m", "m", "deg"))):
        e = np.degrees(err[:, i]) if dof == "pitch" else err[:, i]
        ax.plot(t, e, lw=0.8)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        rmse = math.sqrt(float(np.mean(e ** 2)))
        ax.set_title(f"{dof}: RMSE {rmse:.3g} {unit}, max {float(np.max(np.abs(e))):.3g} {unit}",
                     fontsize=9, loc="left")
    axes[-1].set_xlabel("t (s)")
    return save(fig, Path(path))


def thrust(run: RunData, path) -> Optional[Path]:
    """mu per DoF and the thrusters' electrical power over the mission window."""
    mu = run.role("control")
    mask, held = run.window(), run.held()
    if mu is None or not held.any():
        return None
    finite = held & np.all(np.isfinite(mu), axis=1)
    p = power.vehicle_power(mu[finite]) if finite.any() else np.zeros(0)
    fig = _figure(run, (7.0, 6.0), f"Thrust, {_window_text(run)}")
    axes = fig.subplots(2, 1, sharex=True)
    for i, dof in enumerate(DOFS):
        axes[0].plot(run.times[mask], mu[mask, i], lw=0.7, color=f"C{i}", label=f"mu {dof}")
    axes[0].set_ylabel("mu (1)")
    axes[0].set_ylim(-1.05, 1.05)
    axes[0].set_title("(a) generalised control mu per DoF", fontsize=9, loc="left")
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[1].plot(run.times[finite], p, lw=0.7, color="C3")
    if len(p):
        axes[1].axhline(float(p.mean()), color="k", ls="--", lw=0.8)
    axes[1].set_ylabel("P (W)")
    axes[1].set_title(f"(b) electrical power, P = c |T|^1.5 per thruster (orchestrator/power.py); mean "
                      f"{float(p.mean()) if len(p) else math.nan:.1f} W", fontsize=9, loc="left")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return save(fig, Path(path))


def _zeta(run: RunData, where: str) -> Optional[Tuple[str, np.ndarray]]:
    for name, values in run.columns.items():
        if name.endswith(f".zeta_{where}.value") or name.endswith(f".zeta_{where}"):
            return name, values
    return None


def waves(run: RunData, path) -> Optional[Path]:
    """The surface elevation at the buoy and above the vehicle: (a) the mission window, (b)
    its first :data:`PREVIEW_SEGMENT` s, where the wave's travel from the buoy shows."""
    found = [z for z in (_zeta(run, "buoy"), _zeta(run, "vehicle")) if z is not None]
    mask = run.window()
    if not found or not mask.any():
        return None
    geometry = (run.summary.get("scenario") or {}).get("geometry") or {}
    fig = _figure(run, (8.0, 5.6), f"Wave elevation, {_window_text(run)}")
    axes = fig.subplots(2, 1)
    w0 = run.window_bounds[0]
    segment = mask & (run.times <= w0 + PREVIEW_SEGMENT)
    for ax, m, title in ((axes[0], mask, "(a) the mission window"),
                         (axes[1], segment, f"(b) its first {PREVIEW_SEGMENT:g} s")):
        for (name, values), color in zip(found, ("C7", "C0")):
            if ".zeta_buoy" in name:
                label = "at the buoy"
            else:
                label = "above the vehicle"
                if geometry.get("buoy_distance") is not None:
                    label += f" ({geometry['buoy_distance']:g} m down-wave at the start)"
            ax.plot(run.times[m], values[m], lw=0.8, color=color, label=f"{label}: {name}")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel("zeta (m)")
        ax.set_title(title, fontsize=9, loc="left")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7)
    axes[1].set_xlabel("t (s)")
    return save(fig, Path(path))


def preview_rows(run: RunData) -> Dict[str, Dict[int, Dict[str, str]]]:
    """port -> row -> label -> column name, of the recorded DSWP preview rows."""
    out: Dict[str, Dict[int, Dict[str, str]]] = {}
    for name in run.columns:
        m = _ROW.match(name)
        if m:
            out.setdefault(m["port"], {}).setdefault(int(m["row"]), {})[m["label"]] = name
    return out


def _truth_load(run: RunData) -> Optional[str]:
    """The recorded true wave load: the source of the vehicle's (pose instance's) tau_E input."""
    vehicle = run.instance("pose")
    for c in (run.summary.get("scenario") or {}).get("connections") or []:
        if c.get("to") == f"{vehicle}.tau_E" and run.block(c.get("from", "")) is not None:
            return c["from"]
    return "waves.tau_E" if run.block("waves.tau_E") is not None else None


def _preview_dt(run: RunData, port_column: str) -> float:
    inst = port_column.split(".", 1)[0]
    params = ((run.summary.get("fmus") or {}).get(inst) or {}).get("parameters") or {}
    return float(params.get("dt", run.experiment.get("step", 0.1)))


def preview_series(run: RunData):
    """Per quantity (X, Z, M, zeta) the truth and, per recorded look-ahead L in
    :data:`LOOKAHEADS`, the prediction made at t - L for t, both on the window's points t
    (with t - L recorded): [(label, unit, truth name, [(L, times, predicted, true)])]."""
    rows = preview_rows(run)
    out = []
    truth_load = _truth_load(run)
    step = float(run.experiment.get("step", 0.1))
    mask = run.window()
    quantities = []
    if truth_load is not None and "tau_pred" in rows:
        for label, axis_label in LOADS:
            quantities.append(("tau_pred", label, axis_label, f"{truth_load}.{label}"))
    zv = _zeta(run, "vehicle")
    if zv is not None and "zeta_pred" in rows:
        quantities.append(("zeta_pred", "value", "zeta (m)", zv[0]))
    for port, label, axis_label, truth in quantities:
        if truth not in run.columns:
            continue
        series = []
        for L in LOOKAHEADS:
            some = next(iter(rows[port].values()))[label] if rows[port] else None
            dt = _preview_dt(run, some) if some else step
            j = int(round(L / dt))
            shift = int(round(j * dt / step))     # master steps between t_k and t_k + j dt
            col = rows[port].get(j, {}).get(label)
            if col is None or abs(j * dt - L) > 1e-9 or abs(shift * step - j * dt) > 1e-9:
                continue
            target = np.nonzero(mask)[0]
            target = target[target - shift >= 0]
            made = target - shift
            series.append((L, run.times[target], run.columns[col][made], run.columns[truth][target]))
        if series:
            out.append((axis_label, truth, series))
    return out


def nrmse(predicted: np.ndarray, true: np.ndarray) -> float:
    """RMS error over the standard deviation of the truth (docs/prediction.md)."""
    ok = np.isfinite(predicted) & np.isfinite(true)
    if ok.sum() < 2 or float(np.std(true[ok])) == 0.0:
        return math.nan
    return float(np.sqrt(np.mean((predicted[ok] - true[ok]) ** 2)) / np.std(true[ok]))


def preview(run: RunData, path) -> Optional[Path]:
    """The DSWP's prediction against the truth at the recorded look-aheads."""
    found = preview_series(run)
    if not found:
        return None
    w0, _ = run.window_bounds
    fig = _figure(run, (8.0, 2.4 * len(found) + 1.0),
                  f"Wave preview (DSWP) against the truth, first {PREVIEW_SEGMENT:g} s of the window; "
                  f"error: RMS / std of the truth over the window")
    axes = np.atleast_1d(fig.subplots(len(found), 1, sharex=True))
    for ax, (axis_label, truth, series) in zip(axes, found):
        t_all, true_all = series[0][1], series[0][3]
        seg = t_all <= w0 + PREVIEW_SEGMENT
        ax.plot(t_all[seg], true_all[seg], "k", lw=1.4, label=f"truth ({truth})")
        for i, (L, t, predicted, true) in enumerate(series):
            s = t <= w0 + PREVIEW_SEGMENT
            ax.plot(t[s], predicted[s], color=f"C{i}", lw=0.9, ls=("-", "--", ":")[i % 3],
                    label=f"{L:g} s ahead: error {nrmse(predicted, true):.3f}")
        ax.set_ylabel(axis_label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    axes[-1].set_xlabel("t (s): the time predicted for")
    return save(fig, Path(path))


def preview_note(run: RunData) -> Optional[str]:
    """What the preview figure lacks, and the recording that gives it (None: nothing)."""
    rows = preview_rows(run)
    if not rows:
        return None
    some = next(iter(next(iter(next(iter(rows.values())).values())).values()))
    inst = some.split(".", 1)[0]
    dt = _preview_dt(run, some)
    missing = [L for L in LOOKAHEADS if int(round(L / dt)) not in rows.get("tau_pred", {})]
    if not missing:
        return None
    flags = " ".join(f'--record "{inst}.tau_pred[{int(round(L / dt))}]"' for L in missing)
    return (f"preview.png: no {', '.join(f'{L:g} s' for L in missing)} look-ahead recorded; run with {flags} "
            f"to draw it")


def write_all(folder, out_dir=None) -> List[Path]:
    """Every figure the run in ``folder`` allows, into ``out_dir`` (default the folder)."""
    return draw(load(folder), out_dir)[0]


def draw(run: RunData, out_dir=None) -> Tuple[List[Path], List[str]]:
    """The figures of ``run`` (written into ``out_dir``, default its folder) and the notes on
    those it could not draw."""
    out_dir = Path(out_dir) if out_dir is not None else run.folder
    written, notes = [], list(run.notes)
    needs = {"trajectory.png": "the pose and reference (metrics roles pose, reference) in the window",
             "errors.png": "the pose and reference (metrics roles pose, reference) in the window",
             "thrust.png": "the control (metrics role control) in the window",
             "waves.png": "a zeta_buoy or zeta_vehicle column",
             "preview.png": "a DSWP tau_pred or zeta_pred row and the true load or elevation"}
    for name, fn in zip(NAMES, (trajectory, errors, thrust, waves, preview)):
        path = fn(run, out_dir / name)
        if path is None:
            notes.append(f"{name}: not drawn (needs {needs[name]})")
        else:
            written.append(path)
    note = preview_note(run)
    if note:
        notes.append(note)
    return written, notes
