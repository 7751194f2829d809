"""One run end to end: scenario -> checked system -> co-simulation -> results folder
(``timeseries.csv``, ``summary.json`` and the figures of :mod:`orchestrator.figures`)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Union

import contextlib
import os
import shutil
import signal
import tempfile
import warnings

from . import scenario as scenario_mod
from . import signals
from .feedthrough import check as check_feedthrough
from .locks import FolderLock
from .master import Master, OutputError, RunResult, unzipped
from .mission import notes as mission_notes
from .observers import RESERVE_BYTES, Metrics, Progress, Recorder, StopAtBreach, is_wall_clock
from .scenario import Scenario, ScenarioError
from .system import System, build_system

# A '%.17g' value takes at most 24 characters and its comma: the estimate of timeseries.csv.
_BYTES_PER_VALUE = 25
_SUMMARY_BYTES = 1 << 20          # summary.json, walltime.csv's share and the figures, roughly
_MEMORY_FRACTION = 0.8            # of the available memory a run's recording may take


class OutputFolderError(ScenarioError):
    """The results folder cannot take the run (not writable, not enough space)."""


@dataclass
class Outcome:
    result: RunResult
    out_dir: Path
    summary: dict
    files: List[Path] = field(default_factory=list)
    system: Optional[System] = None

    @property
    def ok(self) -> bool:
        return self.result.status == "ok"

    @property
    def exit_code(self) -> int:
        """The command line's exit status: 0 ok, 1 failed while stepping, 2 failed before the
        first step (an FMU refused its parameters: a bad input), 128 + the signal if
        interrupted (also by a signal that arrived after the last step: the run is complete
        and "ok", but the process was asked to stop)."""
        if self.result.status == "interrupted" or self.result.signal:
            return 128 + (self.result.signal or signal.SIGINT)
        if self.ok:
            return 0
        return 2 if self.result.phase in ("instantiation", "initialisation") else 1

    @property
    def warnings(self) -> List[str]:
        """The FMUs' logged warnings (each once) and the summary's notes on the preview and on
        outputs that do not follow their inputs (orchestrator.feedthrough)."""
        seen: List[str] = []
        for name, messages in self.result.logs.items():
            for m in messages:
                if m.get("status") == "Warning" and m.get("category") != "logAll":
                    text = m["message"].strip()
                    text = text if text.startswith(f"{name}:") else f"{name}: {text}"
                    if text not in seen:
                        seen.append(text)
        seen += [n for n in self.summary.get("notes", []) if n.startswith(("preview:", "feedthrough:", "sea:",
                                                                           "python:"))]
        return seen


def _available_memory() -> Optional[int]:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _file_size_limit() -> Optional[int]:
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    except (ImportError, OSError, ValueError):
        return None
    return None if soft == resource.RLIM_INFINITY else int(soft)


def estimate(system: System) -> Dict[str, int]:
    """The bytes a run's recording takes: on disk (timeseries.csv and walltime.csv at
    '%.17g', plus the summary) and in memory (the recorder's and the metrics' arrays)."""
    rows = system.scenario.experiment.n_steps + 1
    columns = len(system.record) + 1
    metric_columns = sum(len(v) for v in system.roles.values()) + 4
    return {"rows": rows, "disk": rows * columns * _BYTES_PER_VALUE + _SUMMARY_BYTES + RESERVE_BYTES,
            "memory": rows * (columns + metric_columns) * 8}


def check_folder(out: Path, what: str = "results folder", error=None) -> None:
    """``out`` can be created and a file written in it (permission bits do not stop root, a
    read-only mount does); else ``error`` (default :class:`OutputFolderError`)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out) as f:
            f.write(b"probe")
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        raise (error or OutputFolderError)(f"{what} {out} is not writable: {exc.strerror or exc}") from None


def check_output(out: Path, system: System) -> None:
    """Before any FMU is instantiated: the run's rows fit in memory, ``out`` can be created
    and written (a file is actually written: permission bits do not stop root, a read-only
    mount does), the file-size limit admits the estimated time series and the file system
    has room for the estimated results (:func:`estimate`: '%.17g' values of at most 25
    characters with their commas, an upper bound)."""
    need = estimate(system)
    exp = system.scenario.experiment
    memory = _available_memory()
    if memory is not None and need["memory"] > _MEMORY_FRACTION * memory:
        raise ScenarioError(f"experiment: {exp.n_steps} steps of {exp.step!r} s need about "
                            f"{need['memory'] / 1e9:.3g} GB of memory to record; {memory / 1e9:.3g} GB "
                            f"are available")
    check_folder(out)
    limit = _file_size_limit()
    largest = need["disk"] - _SUMMARY_BYTES - RESERVE_BYTES    # timeseries.csv, the largest file
    if limit is not None and largest > limit:
        raise OutputFolderError(f"results folder {out}: the file-size limit (ulimit -f) of {limit} bytes is "
                                f"below the time series' estimated {largest / 1e6:.3g} MB "
                                f"({need['rows']} rows)")
    free = shutil.disk_usage(out).free
    if need["disk"] > free:
        raise OutputFolderError(f"results folder {out}: not enough space for the run's results "
                                f"(about {need['disk'] / 1e6:.3g} MB for {need['rows']} rows; "
                                f"{free / 1e6:.3g} MB free)")


@contextlib.contextmanager
def python_warnings_as_notes(notes: List[str]):
    """Python warnings during the block (numpy's "overflow encountered in multiply" from an
    FMU's model, say) become notes ("python: RuntimeWarning: ... (waves/loads.py:96)", each
    once), which the summary records and the command line prints, instead of raw lines on
    stderr. Attributed to the module, not to an instance: FMUs built from the same sources
    share their modules."""
    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        where = str(filename).replace(os.sep, "/").rsplit("/resources/", 1)[-1]
        where = where.split("/", 1)[-1] if where.startswith("wave_preview_") else where
        note = f"python: {category.__name__}: {message} ({where}:{lineno})"
        if note not in notes:
            notes.append(note)

    warnings.showwarning = show
    try:
        yield notes
    finally:
        warnings.showwarning = previous


def default_out_dir(scenario: Scenario) -> Path:
    return Path("results") / scenario.name


def run(scenario: Union[Scenario, str, Path], out_dir=None, algorithm: Optional[str] = None,
        quiet: bool = True, fmu_dir=None, figures: bool = True,
        log: Optional[Callable[[str], None]] = print) -> Outcome:
    """Co-simulate ``scenario`` (a :class:`Scenario` or a path to its file) and write the
    results into ``out_dir`` (default ``results/<scenario name>/``), which the run holds
    locked for its life (:mod:`orchestrator.locks`). Scenario errors, a results folder that
    cannot take the run (:func:`check_output`) or is another run's raise ``ScenarioError``
    before any FMU is instantiated; a signal before the run starts raises
    :class:`orchestrator.signals.Interrupted` (a ``KeyboardInterrupt``). An FMU failing
    during the run, or the disk filling up, gives an :class:`Outcome` with status "failed",
    SIGINT / SIGTERM one with status "interrupted", each with everything recorded up to
    then written."""
    if not isinstance(scenario, Scenario):
        scenario = scenario_mod.load(scenario)
    if algorithm is not None and algorithm != scenario.experiment.algorithm:
        scenario = scenario.with_algorithm(algorithm)
    system = build_system(scenario, fmu_dir=fmu_dir, log=None if quiet else log)
    out = Path(out_dir) if out_dir is not None else default_out_dir(scenario)
    for inst in system.instances.values():   # archive limits, TMPDIR's name and room: exit 2
        unzipped(inst.path)
    signals.check()                  # a signal so far: nothing is written, the run does not start
    lock = FolderLock(out).acquire()     # one run or study per folder, before anything is written
    release = signals.at_abort(lock.release)
    try:
        check_output(out, system)
        system.notes.extend(check_feedthrough(system))
        if any("mission_duration" in i.parameters for i in system.instances.values()):   # a mission is flown
            exp = system.scenario.experiment
            system.notes.extend(mission_notes(system.scenario.mission, exp.warmup, exp.stop))
        signals.check()
        signals.commit()             # from here on the run's folder is written: signals wait
        return _run(system, out, quiet, figures)
    finally:
        signals.discard(release)
        lock.release()


def _run(system: System, out: Path, quiet: bool, figures: bool) -> Outcome:
    metrics = Metrics()
    recorder = Recorder(out, metrics)
    progress = Progress(disable=True if quiet else None)
    try:
        with python_warnings_as_notes(system.notes):
            result = Master(system).run([metrics, recorder, progress, StopAtBreach()])
    except OutputError as exc:    # the folder became unusable before the run started
        raise OutputFolderError(str(exc)) from None
    if recorder.error and result.status == "ok":
        result.status, result.message = "failed", recorder.error
    files = [out / recorder.summary.get("files", {}).get("timeseries", "timeseries.csv"), out / "summary.json"]
    if any(is_wall_clock(v) for v in system.record):
        files.append(out / "walltime.csv")
    if figures and not recorder.error:
        with signals.deferred() as caught:
            from . import figures as figures_mod

            try:
                files += figures_mod.write_all(out)   # from the files just written, as `plot`
            except OSError as exc:
                result.status = "failed" if result.status == "ok" else result.status
                result.message = result.message or f"cannot write the figures in {out}: {exc.strerror or exc}"
        result.signal = result.signal or caught[0]
    return Outcome(result, out, recorder.summary, files, system)
