"""Observers of a co-simulation run (:class:`orchestrator.master.Observer`): the recorder
(``timeseries.csv`` streamed as the run goes, ``walltime.csv`` for the wall-clock outputs,
``summary.json`` written atomically; docs/reliability.md), the progress bar, and the
tracking and power metrics of the paper's results (Section "Trajectory Tracking
Performance").

Metrics (over the mission window [warmup, stop], the communication points t_k in it):

* per DoF (surge x, heave depth, pitch theta) the RMSE and the maximum absolute error of the
  TRUE pose (role ``pose``, default ``vehicle.eta``) against the reference (role
  ``reference``, default ``reference.x_ref``), e = eta - x_ref; pitch also in degrees;
* the thruster electrical power from the control (role ``control``, default
  ``controller.mu``) through :mod:`orchestrator.power`: mean power and energy, with mu_k held
  over [t_k, t_k + h) for the t_k in [warmup, stop).

A missing role skips the metrics that need it, with a note in the summary. Every
``preview_valid`` output the master reads is watched too: the fraction of the window in which
it was 1 goes into the metrics, and a note (printed by the CLI) when it was not 1 throughout.
"""
from __future__ import annotations

import errno
import json
import math
import os
import platform
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from . import power
from .master import Layout, Observer, OutputError, RunEnded, RunResult
from .mission import summary as mission_summary
from .system import System

DOFS = ("surge", "heave", "pitch")
ROLES = ("pose", "reference", "control", "solver")
PACKAGES = ("numpy", "scipy", "casadi", "fmpy", "pythonfmu", "matplotlib", "tqdm")
# A communication point t_k counts as inside [warmup, stop] within this fraction of a step
# (t_k = start + k h carries rounding error).
_GRID_TOL = 1e-6


def versions() -> Dict[str, str]:
    """This package's version (also every FMU's), Python's and the third-party packages'."""
    from components import __version__

    out = {"wave-preview-nmpc": __version__, "python": platform.python_version()}
    for pkg in PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


class Series(Observer):
    """Keeps the values of some variables at every communication point (n + 1 rows)."""

    def __init__(self, variables: Sequence = ()):
        self.variables = list(variables)
        self.times = np.zeros(0)
        self.data = np.zeros((0, len(self.variables)))
        self.rows = 0

    def on_start(self, system: System, layout: Layout) -> None:
        n = system.scenario.experiment.n_steps + 1
        self._idx = layout.indices(self.variables)
        self.times = np.zeros(n)
        self.data = np.zeros((n, len(self.variables)))
        self.rows = 0

    def on_step(self, k: int, t: float, values: np.ndarray) -> None:
        self.times[k] = t
        np.take(values, self._idx, out=self.data[k])
        self.rows = k + 1


# Outputs that measure wall-clock time (the NMPC's stats.solve_time): they differ between
# reruns, so the recorder keeps them out of timeseries.csv, in walltime.csv.
WALL_CLOCK_NAMES = ("solve_time",)
TIMESERIES, PARTIAL, WALLTIME, SUMMARY = ("timeseries.csv", "timeseries.partial.csv", "walltime.csv",
                                         "summary.json")
WALL_PARTIAL = "walltime.partial.csv"
# Files of an earlier run in the folder that would look current next to a new run's.
# (The figures are orchestrator.figures.NAMES, listed here without importing matplotlib.)
STALE = (TIMESERIES, PARTIAL, WALLTIME, WALL_PARTIAL, "trajectory.png", "errors.png", "thrust.png", "waves.png",
         "preview.png")
RESERVE = ".space-reserve"       # freed to write the summary when the disk fills up
RESERVE_BYTES = 256 * 1024
_OUT_OF_SPACE = (errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", errno.ENOSPC))


def is_wall_clock(variable) -> bool:
    return variable.name.rsplit(".", 1)[-1] in WALL_CLOCK_NAMES


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


def write_atomic(path: Path, text, mode: int = _FILE_MODE) -> None:
    """Write ``text`` (str, or bytes) to ``path`` through a temporary file in the same folder
    and ``os.replace``: a reader (or a kill) never sees a half-written file. ``mode``: as
    open() would create it (mkstemp makes it 0600)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, mode)
        with (os.fdopen(fd, "wb") if isinstance(text, bytes) else os.fdopen(fd, "w", newline="\n")) as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def describe_os_error(exc: OSError, path) -> str:
    if exc.errno in _OUT_OF_SPACE:
        return f"out of space writing {path}: {exc.strerror or exc}"
    return f"cannot write {path}: {exc.strerror or exc}"


class Recorder(Series):
    """Writes ``timeseries.csv`` (time and the ``record`` variables, '%.17g' so that a run
    repeated with the same seeds gives a byte-identical file), ``walltime.csv`` (time and the
    recorded wall-clock outputs, :data:`WALL_CLOCK_NAMES`, if any) and ``summary.json``.

    The folder is marked at the start: the files of an earlier run (:data:`STALE`) are
    removed and ``summary.json`` says status "running" (written atomically, as every
    summary). The rows are streamed to ``timeseries.partial.csv`` as the run goes, flushed
    every ``flush_seconds`` of simulated time, and the file is renamed ``timeseries.csv``
    when the run ends (also a failed or interrupted one: it then holds the rows up to the
    end). A killed process therefore leaves the rows up to its last flush in
    ``timeseries.partial.csv`` beside a summary saying "running". Running out of space
    raises :class:`OutputError` (the run fails); the partial file keeps its name and the
    summary, written with the space of a small reserve file freed for it, says so."""

    def __init__(self, out_dir, metrics: Optional["Metrics"] = None, flush_seconds: float = 2.0):
        super().__init__()
        self.out_dir = Path(out_dir)
        self.metrics = metrics
        self.flush_seconds = float(flush_seconds)
        self.summary: Dict[str, Any] = {}
        self.error: Optional[str] = None          # why the results could not all be written
        self._file = None
        self._wfile = None
        self._written = 0
        self._whole = [0, 0]          # each file's size after its last whole row (byte offsets)

    def on_start(self, system: System, layout: Layout) -> None:
        self.system = system
        self.variables = list(system.record)
        super().on_start(system, layout)
        self.error = None
        self._written = 0
        self._columns = np.array([i for i, v in enumerate(self.variables) if not is_wall_clock(v)], dtype=np.intp)
        self._wall = np.array([i for i, v in enumerate(self.variables) if is_wall_clock(v)], dtype=np.intp)
        exp = system.scenario.experiment
        self._every = max(1, int(self.flush_seconds / exp.step))
        out = self.out_dir
        try:
            out.mkdir(parents=True, exist_ok=True)
            for name in STALE:
                try:
                    (out / name).unlink()
                except FileNotFoundError:
                    pass
            write_atomic(out / SUMMARY, json.dumps(
                {"name": system.scenario.name, "status": "running",
                 "message": "the run has not finished (or was killed): the rows written so far are in "
                            f"{PARTIAL}", "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                 "pid": os.getpid()}, indent=2) + "\n")
            with open(out / RESERVE, "wb") as f:
                f.write(b"\0" * RESERVE_BYTES)
            self._file = open(out / PARTIAL, "w", newline="\n")
            self._file.write(",".join(["time"] + [self.variables[i].full for i in self._columns]) + "\n")
            if len(self._wall):
                self._wfile = open(out / WALL_PARTIAL, "w", newline="\n")
                self._wfile.write(",".join(["time"] + [self.variables[i].full for i in self._wall]) + "\n")
            for f in (self._file, self._wfile):
                if f is not None:
                    f.flush()
            self._whole = [f.tell() if f is not None else 0 for f in (self._file, self._wfile)]
        except OSError as exc:
            self.error = describe_os_error(exc, exc.filename or out)
            self._close()
            raise OutputError(f"results folder {out}: {self.error}") from None

    def on_step(self, k: int, t: float, values: np.ndarray) -> None:
        super().on_step(k, t, values)
        if self.rows - self._written >= self._every and self._file is not None:
            self._flush()

    def _flush(self) -> None:
        try:
            self._write_rows(self._file, self._written, self.rows, self._columns)
            self._file.flush()
            if self._wfile is not None:
                self._write_rows(self._wfile, self._written, self.rows, self._wall)
                self._wfile.flush()
        except OSError as exc:
            self.error = describe_os_error(exc, self.out_dir / PARTIAL)
            self._cut_to_whole_rows()
            self._close()
            raise OutputError(self.error) from None
        self._written = self.rows
        self._whole = [f.tell() if f is not None else 0 for f in (self._file, self._wfile)]

    def _cut_to_whole_rows(self) -> None:
        """After a failed write (a full disk), cut each file back to its last whole row
        (part of a chunk may have reached the disk; shortening a file needs no space) and
        close it under its buffer, whose rest must never reach the disk."""
        for attr, size in zip(("_file", "_wfile"), self._whole):
            f = getattr(self, attr)
            if f is None:
                continue
            setattr(self, attr, None)
            try:
                os.ftruncate(f.fileno(), size)
            except (OSError, ValueError):
                pass
            try:
                f.buffer.raw.close()
                f.close()
            except (OSError, ValueError, AttributeError):
                pass

    def _write_rows(self, f, start: int, stop: int, columns) -> None:
        if stop > start:
            rows = np.column_stack([self.times[start:stop], self.data[start:stop][:, columns]])
            np.savetxt(f, rows, fmt="%.17g", delimiter=",")

    def _close(self) -> None:
        for attr, name in (("_file", PARTIAL), ("_wfile", WALL_PARTIAL)):
            f = getattr(self, attr)
            if f is not None:
                setattr(self, attr, None)
                try:
                    f.close()
                except OSError as exc:
                    self.error = self.error or describe_os_error(exc, self.out_dir / name)

    def on_end(self, result: RunResult) -> None:
        out = self.out_dir
        if self._file is not None:
            try:
                self._flush()
                self._close()
                os.replace(out / PARTIAL, out / TIMESERIES)
                if len(self._wall):
                    os.replace(out / WALL_PARTIAL, out / WALLTIME)
            except (OSError, OutputError) as exc:
                self.error = self.error or describe_os_error(exc, out / PARTIAL)
                self._close()
        self.summary = self.make_summary(result)
        text = json.dumps(_finite(self.summary), indent=2, allow_nan=False, default=_jsonable) + "\n"
        for attempt in range(2):
            if attempt or self.error:   # free the reserve for the summary
                try:
                    (out / RESERVE).unlink()
                except OSError:
                    pass
            try:
                write_atomic(out / SUMMARY, text)
                break
            except OSError as exc:
                if attempt:
                    self.error = (self.error + "; " if self.error else "") + describe_os_error(exc, out / SUMMARY)
        try:
            (out / RESERVE).unlink()
        except OSError:
            pass

    def write_csv(self, path: Path, columns=None) -> None:
        """The recorded rows (of ``columns``, default those of timeseries.csv) as a CSV file."""
        columns = self._columns if columns is None else columns
        header = ",".join(["time"] + [self.variables[i].full for i in columns])
        with open(path, "w", newline="\n") as f:
            f.write(header + "\n")
            self._write_rows(f, 0, self.rows, columns)

    def make_summary(self, result: RunResult) -> Dict[str, Any]:
        scenario = self.system.scenario
        exp = scenario.experiment
        return {
            "scenario": scenario.data,
            "name": scenario.name,
            "source": str(scenario.source) if scenario.source else None,
            "status": "failed" if self.error and result.status == "ok" else result.status,
            "message": result.message or (self.error or ""),
            "signal": result.signal,
            "output_error": self.error,
            "files": {"timeseries": TIMESERIES if (self.out_dir / TIMESERIES).exists() else PARTIAL,
                      # complete: the run went to its end (or its outcome) and every row is written
                      "timeseries_rows": self._written,
                      "timeseries_complete": not self.error and result.status == "ok",
                      "walltime": WALLTIME if len(self._wall) else None},
            "failed_instance": result.failed_instance,
            "failed_time": result.failed_time,
            "failed_phase": result.phase or None,
            "algorithm": result.algorithm,
            "order": result.order,
            "seeds": scenario.seeds(),
            "experiment": {"start": exp.start, "stop": exp.stop, "step": exp.step,
                           "warmup": exp.warmup, "n_steps": exp.n_steps},
            "mission": mission_summary(scenario.mission, exp.warmup),
            "overrides": dict(scenario.overrides),
            "steps_done": result.steps,
            "samples": self.rows,
            "simulated_time": result.steps * exp.step,
            "wall_time": result.wall,
            "real_time_factor": _rtf(result.steps * exp.step, result.wall.get("loop", 0.0)),
            "fmus": {name: {"fmu": inst.fmu, "path": str(inst.path),
                            "model_identifier": inst.model_identifier,
                            "parameters": inst.readable_parameters()}
                     for name, inst in self.system.instances.items()},
            "metrics": self.metrics.result() if self.metrics is not None else None,
            # A run that completed but in which the vehicle lost control (metrics.loss_of_control).
            "control_lost": bool(((self.metrics.result() if self.metrics is not None else None) or {})
                                 .get("loss_of_control", {}).get("lost_control", False)),
            # What happened to the vehicle (orchestrator.outcome.events) and whether the run
            # stopped early as an outcome (a breach: master.RunEnded).
            "outcome": _outcome(self.metrics),
            "events": self.metrics.events() if self.metrics is not None else [],
            "ended": result.ended,
            # A sea read from a file (orchestrator.measured_sea): what was read, Hs, Tp, the fit.
            "sea": scenario.measured.summary() if scenario.measured is not None else None,
            "notes": list(self.system.notes) + (list(scenario.measured.notes) if scenario.measured is not None else [])
                     + (self.metrics.notes if self.metrics is not None else []),
            "versions": versions(),
            "logs": result.logs,
        }


class Progress(Observer):
    """tqdm progress bar on stderr: simulated time and the real-time factor. Refreshed at
    most every 100 steps or every second of wall time; off with ``disable`` or when stderr
    is not a terminal."""

    def __init__(self, disable: Optional[bool] = None, every_steps: int = 100, every_seconds: float = 1.0):
        self.disable = (not sys.stderr.isatty()) if disable is None else disable
        self.every_steps = every_steps
        self.every_seconds = every_seconds
        self.bar = None

    def on_start(self, system: System, layout: Layout) -> None:
        if self.disable:
            return
        from tqdm import tqdm

        exp = system.scenario.experiment
        self.start, self.h = exp.start, exp.step
        self.bar = tqdm(total=round(exp.stop - exp.start, 9), unit="s", file=sys.stderr,
                        desc=system.scenario.name, bar_format="{desc}: {percentage:3.0f}%|{bar}| "
                        "t = {n:.1f}/{total:.1f} s [{elapsed}<{remaining}{postfix}]")
        self.wall0 = self.last_wall = time.perf_counter()
        self.last_k = 0

    def on_step(self, k: int, t: float, values: np.ndarray) -> None:
        if self.bar is None or (k - self.last_k < self.every_steps
                                and time.perf_counter() - self.last_wall < self.every_seconds):
            return
        self._refresh(k)

    def _refresh(self, k: int) -> None:
        now = time.perf_counter()
        simulated = k * self.h
        self.bar.n = round(simulated, 9)
        self.bar.set_postfix_str(f"{_rtf(simulated, now - self.wall0):.1f}x real time", refresh=False)
        self.bar.refresh()
        self.last_k, self.last_wall = k, now

    def on_end(self, result: RunResult) -> None:
        if self.bar is not None:
            self._refresh(result.steps)
            self.bar.close()
            self.bar = None


class Metrics(Series):
    """RMSE, maximum error and thruster power over the mission window (module docstring)."""

    def __init__(self):
        super().__init__()
        self.notes: List[str] = []
        self._result: Optional[Dict[str, Any]] = None

    def on_start(self, system: System, layout: Layout) -> None:
        self.exp = system.scenario.experiment
        self.roles = {r: vs for r, vs in system.roles.items() if r in ROLES}
        self.variables, self._offset = [], {}
        for role in ROLES:
            if role in self.roles:
                self._offset[role] = len(self.variables)
                self.variables.extend(self.roles[role])
        self.notes = []
        if "pose" not in self.roles or "reference" not in self.roles:
            self.notes.append("metrics: tracking errors skipped (pose or reference variables absent)")
        if "control" not in self.roles:
            self.notes.append("metrics: power skipped (control variables absent)")
        self._result = None
        # Every preview flag the master reads (the DSWP's preview_valid): a run whose preview
        # was not valid over the whole mission window says so in its notes.
        self.preview = [v for inst in getattr(system, "instances", {}).values() for v in inst.outputs()
                        if v.name == "preview_valid" and v.full in layout.index]
        self._offset["preview"] = len(self.variables)
        self.variables.extend(self.preview)
        super().on_start(system, layout)

    def column(self, role: str) -> Optional[np.ndarray]:
        """The role's variables over the recorded rows, shape (rows, n), or None."""
        if role not in self._offset:
            return None
        start = self._offset[role]
        width = len(self.preview) if role == "preview" else len(self.roles[role])
        return self.data[:self.rows, start:start + width]

    def _preview_notes(self, mask: np.ndarray) -> List[str]:
        notes = []
        flags = self.column("preview")
        t = self.times[:self.rows][mask]
        for i, v in enumerate(self.preview):
            valid = flags[mask, i] >= 0.5
            if not len(t) or valid.all():
                continue
            window = f"[{self.exp.warmup:g}, {self.exp.stop:g}] s"
            if not valid.any():
                notes.append(f"preview: {v.full} was never 1 in the mission window {window}: the "
                             f"controller ran without wave preview for the whole mission")
            else:
                notes.append(f"preview: {v.full} was 1 on only {100.0 * valid.mean():.1f} % of the mission "
                             f"window {window} (first at t = {float(t[valid][0]):.10g} s)")
        return notes

    def events(self) -> List[Dict[str, Any]]:
        """Tumble and breach over the whole recorded run (``orchestrator.outcome.events``)."""
        from .outcome import events
        pose = self.column("pose")
        if pose is None or not self.rows:
            return []
        t = self.times[:self.rows]
        finite = np.all(np.isfinite(pose), axis=1)
        return events(t[finite], pose[finite])

    def window(self) -> np.ndarray:
        """Boolean mask of the recorded communication points in [warmup, stop]."""
        tol = _GRID_TOL * self.exp.step
        t = self.times[:self.rows]
        return (t >= self.exp.warmup - tol) & (t <= self.exp.stop + tol)

    def result(self) -> Dict[str, Any]:
        if self._result is not None:
            return self._result
        mask = self.window()
        t = self.times[:self.rows][mask]
        out: Dict[str, Any] = {"window": [self.exp.warmup, self.exp.stop],
                               "window_covered": [float(t[0]), float(t[-1])] if len(t) else None,
                               "samples": int(mask.sum())}
        pose, ref = self.column("pose"), self.column("reference")
        if pose is not None and ref is not None and len(t):
            err = (pose - ref)[mask]
            rmse = np.sqrt(np.mean(err ** 2, axis=0))
            emax = np.max(np.abs(err), axis=0)
            for i, dof in enumerate(DOFS):
                out[dof] = {"rmse": float(rmse[i]), "max_error": float(emax[i])}
            out["pitch"]["rmse_deg"] = math.degrees(out["pitch"]["rmse"])
            out["pitch"]["max_error_deg"] = math.degrees(out["pitch"]["max_error"])
        mu = self.column("control")
        if mu is not None and len(t):
            # mu_k is held over [t_k, t_k + h): the energy uses the points before stop.
            held = mask & (self.times[:self.rows] < self.exp.stop - _GRID_TOL * self.exp.step)
            p = power.vehicle_power(mu[held]) if held.any() else np.zeros(0)
            duration = held.sum() * self.exp.step
            energy = float(p.sum() * self.exp.step)
            out["power"] = {"mean_W": energy / duration if duration > 0 else 0.0,
                            "max_W": float(p.max()) if len(p) else 0.0, "energy_J": energy,
                            "duration_s": float(duration), "model": "P = c |T|^1.5 per thruster",
                            "c_W_per_N1.5": power.POWER_COEFFICIENT}
        if pose is not None and ref is not None and len(t):
            out["loss_of_control"] = _loss_of_control(t, pose[mask], ref[mask])
        stats = self.column("solver")
        if stats is not None and len(t):
            out["solver"] = _solver_summary(self.roles["solver"], stats[mask])
        if self.preview:
            flags = self.column("preview")[mask]
            out["preview_valid_fraction"] = {v.full: float(np.mean(flags[:, i] >= 0.5)) if len(t) else 0.0
                                             for i, v in enumerate(self.preview)}
            self.notes.extend(self._preview_notes(mask))
        self._result = out
        return out


def _outcome(metrics: Optional["Metrics"]) -> Optional[str]:
    """"completed", or the kind of the run's first event; None without a pose to judge."""
    if metrics is None or metrics.column("pose") is None:
        return None
    found = metrics.events()
    return found[0]["kind"] if found else "completed"


class StopAtBreach(Observer):
    """Ends the run as an outcome (``master.RunEnded``, status "ok") at the first
    communication point where the pose role's depth is < 0: the vehicle centre above the
    still-water surface, where the wave load and the submerged model end
    (``orchestrator.outcome``). Goes last in the observer list, so that the others have
    recorded that point. Without a pose role it does nothing."""

    def on_start(self, system: System, layout: Layout) -> None:
        pose = system.roles.get("pose") or []
        self._depth = layout.index[pose[1].full] if len(pose) == 3 else None

    def on_step(self, k: int, t: float, values: np.ndarray) -> None:
        if self._depth is not None and values[self._depth] < 0.0:
            raise RunEnded("breach", t, f"the vehicle breached the surface (depth "
                                        f"{float(values[self._depth]):.4g} m) at t = {t:.10g} s")


def _loss_of_control(t, pose, ref) -> Dict[str, Any]:
    """The loss-of-control verdict (``orchestrator.outcome``) on the window; a
    non-finite pose (a diverged run) is a loss of control too."""
    from .outcome import loss_of_control

    finite = np.all(np.isfinite(pose), axis=1) & np.all(np.isfinite(ref), axis=1)
    if not finite.all():
        first = float(t[~finite][0])
        return {"lost_control": True, "time": first, "reason": "non-finite pose"}
    return loss_of_control(t, pose, ref)


def _solver_summary(variables, data: np.ndarray) -> Dict[str, Any]:
    """Per solver-statistics output over the window: the last value, median, 95th percentile
    and maximum; for integer codes (status, fallback kind) also how often each value occurs."""
    out: Dict[str, Any] = {}
    for i, v in enumerate(variables):
        col = data[:, i]
        col = col[np.isfinite(col)]
        if not len(col):
            continue
        label = v.name.split(".")[-1]
        entry = {"last": float(col[-1]), "median": float(np.median(col)),
                 "p95": float(np.percentile(col, 95)), "max": float(col.max())}
        if label in ("status", "fallback"):
            values, counts = np.unique(col, return_counts=True)
            entry["counts"] = {str(int(val)): int(c) for val, c in zip(values, counts)}
        out[label] = entry
    return out


def _rtf(simulated: float, wall: float) -> float:
    return simulated / wall if wall > 0 else 0.0


def _finite(value):
    """JSON has no NaN or infinity: such values (from a failed run) become null."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (float, np.floating)) and not math.isfinite(value):
        return None
    return value


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON-serialisable: {value!r}")
