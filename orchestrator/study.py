"""Studies: the paper's matrix of sea states x controllers (Section "Results"), over many
wave-phase and noise seeds, run in parallel on the local cores, with a report
(:mod:`orchestrator.report`).

A study file is a TOML file with a ``[study]`` table (``python -m orchestrator run FILE``
recognises it by that table)::

    name = "paper"                  # optional, default: the file's stem; the report folder
    description = "..."             # is results/<name>/ unless --out says otherwise

    [study]
    cases = ["W1", "W2", "W3"]      # required: sea states; each run's sea.state is its case
    seeds = 4                       # optional, default 1: M runs per case and controller
    wave_seed = 1                   # optional, default 1: run i (0-based) has sea.seed =
    noise_seed = 2                  #   wave_seed + i and noise.seed = noise_seed + i, the same
                                    #   for every controller (comparisons are paired by seed)
    workers = 2                     # optional, default: the number of cores
    run_figures = false             # optional, default false: each run's own figures

    [study.controllers]             # required: controller name -> scenario file, with
    cpd = "cpd_{case}.toml"         #   {case} replaced by the case (paths relative to this
    ff = "ff_{case}.toml"           #   file)
    nmpc = "nmpc_{case}.toml"

    [study.controllers.nmpc_rel]    # long form: a scenario with parameter overrides
    scenario = "nmpc_{case}.toml"
    label = "NMPC, relative-velocity drag"
    physics = { drag = "relative" } # a [physics] table merged over the study's (below)

    [study.physics]                 # optional: merged over every run's [physics]
    preset = "consistent"           #   (orchestrator.scenario; keys preset, munk, drag,
                                    #   wave_inertia), e.g. the same matrix in another preset

    [study.experiment]              # optional: overrides of every run's [experiment]
    stop = 330.0                    #   (start, stop, step, warmup, algorithm), e.g. a short
    warmup = 300.0                  #   mission for a quick look

    [[study.compare]]               # optional: paired comparisons, the reduction of the
    candidate = "nmpc"              #   candidate's RMSE and maximum error against the
    baseline = "ff"                 #   baseline's, per case, DoF and seed; default: nmpc vs
    label = "NMPC vs FF"            #   ff, ff vs cpd, nmpc vs cpd (those whose controllers
                                    #   are in the study)

    [study.figures]                 # optional
    trajectory_case = "W1"          # the paper's Fig. traj_spacial (default: the first case)
    time_history_case = "W2"        # Fig. traj_time_history (default: the second case)
    segment = [300.0, 400.0]        # its time segment (default: the first 100 s of the mission)

Every key not listed is an error naming it. A controller's parameter overrides name
instances of its scenario (``fmus.<instance>.parameters``); an unknown instance is an error.

The study's output folder::

    <out>/study.json               the plan and every run's status, seeds, folder, wall time
    <out>/fmus/*.fmu               the FMUs every run used (built once, before the workers)
    <out>/runs/<controller>_<case>_seed<i>/   each run's results folder (orchestrator.run):
                                   timeseries.csv, summary.json, run.json (what was run)
    <out>/report.md, results.csv, runs.csv, reductions.csv, report.json, *.png  (the report)

Running
    The FMUs are built (or found current) once in the parent process and copied into
    ``<out>/fmus/``, so that a rebuild elsewhere cannot change them under a running study;
    every run's scenario points at those copies. The runs go to a
    :class:`concurrent.futures.ProcessPoolExecutor` with the "spawn" context (each worker
    loads its own FMUs), longest first. A run whose FMU fails is reported with status
    "failed" and its message, an exception in a worker with status "error"; the others go
    on. ``reuse=True`` keeps a run whose folder holds a successful run of exactly the same
    scenario and FMU sources.

Selecting (``controllers=``, ``cases=``): only the selected runs are planned, and only
their scenario files must exist; a requested one that is missing stops the study before
anything runs, naming every missing file.
"""
from __future__ import annotations

import copy
import json
import math
import os
import shutil
import sys
import time
import tomllib
import traceback
import zipfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from . import scenario as sc
from .scenario import ScenarioError, name_and_description, read_toml

MAX_SEEDS = 100_000      # runs per case and controller (the plan is built in memory)
EXPERIMENT_KEYS = ("start", "stop", "step", "warmup", "algorithm")
_STUDY_KEYS = ("cases", "seeds", "wave_seed", "noise_seed", "workers", "run_figures", "controllers",
               "experiment", "compare", "figures", "physics")
_CONTROLLER_KEYS = ("scenario", "label", "parameters", "physics")
_COMPARE_KEYS = ("candidate", "baseline", "label")
_FIGURE_KEYS = ("trajectory_case", "time_history_case", "segment")
LABELS = {"cpd": "C-PD", "ff": "FF", "nmpc": "NMPC"}
DEFAULT_COMPARE = (("nmpc", "ff"), ("ff", "cpd"), ("nmpc", "cpd"))
# Relative cost of one run by controller (scheduling order only: the longest start first).
_COST = {"nmpc": 10.0, "ff": 2.5, "cpd": 1.0}


class StudyInterrupted(KeyboardInterrupt):
    """A study stopped by a signal (``signal``: the one, when known)."""

    def __init__(self, message: str = "", signal: Optional[int] = None):
        super().__init__(message)
        self.signal = signal


class StudyError(ScenarioError):
    """A study file that does not follow the format, or a requested scenario that is missing."""


@dataclass(frozen=True)
class Controller:
    """One arm of the study: a scenario file per case, with optional parameter overrides."""

    name: str
    scenario: str                                   # template with {case}
    label: str
    parameters: Dict[str, Dict[str, Any]] = field(default_factory=dict)
    physics: Dict[str, str] = field(default_factory=dict)   # merged over the study's physics

    def path(self, base_dir: Path, case: str) -> Path:
        p = Path(self.scenario.replace("{case}", case)).expanduser()
        return p if p.is_absolute() else Path(base_dir) / p


@dataclass(frozen=True)
class Comparison:
    candidate: str
    baseline: str
    label: str


@dataclass(frozen=True)
class Study:
    name: str
    description: str
    cases: Tuple[str, ...]
    controllers: Dict[str, Controller]
    seeds: int
    wave_seed: int
    noise_seed: int
    workers: int
    run_figures: bool
    experiment: Dict[str, Any]
    compare: Tuple[Comparison, ...]
    figures: Dict[str, Any]
    base_dir: Path
    source: Optional[Path]
    data: Dict[str, Any] = field(repr=False, default_factory=dict)
    physics: Dict[str, str] = field(default_factory=dict)   # [study.physics]


@dataclass(frozen=True)
class RunSpec:
    """One run of the matrix: controller x case x seed index."""

    controller: str
    case: str
    seed_index: int
    sea_seed: int
    noise_seed: int
    scenario_path: Path

    @property
    def key(self) -> str:
        return f"{self.controller}_{self.case}_seed{self.seed_index}"


# ---------------------------------------------------------------------------- parsing
def is_study(path) -> bool:
    """True when ``path`` is a TOML file with a ``[study]`` table."""
    try:
        return isinstance(tomllib.loads(Path(path).read_text()).get("study"), dict)
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return False


def load(path) -> Study:
    """Read and check a study file."""
    path = Path(path)
    data = read_toml(path, "study", StudyError)
    return parse(data, default_name=path.stem, base_dir=path.resolve().parent, source=path.resolve())


def parse(data: Dict[str, Any], default_name: str = "study", base_dir=None,
          source: Optional[Path] = None) -> Study:
    """Check the parsed TOML ``data`` against the format (module docstring)."""
    _only(data, ("name", "description", "study"), "")
    name, description = name_and_description(data, default_name, StudyError)
    st = data.get("study")
    if not isinstance(st, dict):
        raise StudyError("missing section [study]")
    _only(st, _STUDY_KEYS, "study")

    cases = st.get("cases")
    if (not isinstance(cases, list) or not cases or not all(isinstance(c, str) and c for c in cases)
            or len(set(cases)) != len(cases)):
        raise StudyError(f"study.cases must be a non-empty list of distinct sea-state names, got {cases!r}")
    seeds = _int("study.seeds", st.get("seeds", 1), minimum=1, maximum=MAX_SEEDS)
    wave_seed = _int("study.wave_seed", st.get("wave_seed", 1), minimum=0)
    noise_seed = _int("study.noise_seed", st.get("noise_seed", 2), minimum=0)
    _seed_range(seeds, wave_seed, noise_seed)
    workers = _int("study.workers", st.get("workers", os.cpu_count() or 1), minimum=1)
    run_figures = st.get("run_figures", False)
    if not isinstance(run_figures, bool):
        raise StudyError(f"study.run_figures must be true or false, got {run_figures!r}")

    controllers = _controllers(st.get("controllers"))
    experiment = dict(st.get("experiment", {}))
    if not isinstance(st.get("experiment", {}), dict):
        raise StudyError(f"study.experiment must be a table, got {st.get('experiment')!r}")
    _only(experiment, EXPERIMENT_KEYS, "study.experiment")

    compare = _compare(st.get("compare"), controllers)
    figures = dict(st.get("figures", {}))
    if not isinstance(st.get("figures", {}), dict):
        raise StudyError(f"study.figures must be a table, got {st.get('figures')!r}")
    _only(figures, _FIGURE_KEYS, "study.figures")
    for key in ("trajectory_case", "time_history_case"):
        if key in figures and figures[key] not in cases:
            raise StudyError(f"study.figures.{key} must be one of the cases {cases}, got {figures[key]!r}")
    if "segment" in figures:
        seg = figures["segment"]
        if (not isinstance(seg, list) or len(seg) != 2 or not all(_is_number(v) for v in seg)
                or not seg[0] < seg[1]):
            raise StudyError(f"study.figures.segment must be [t0, t1] with t0 < t1, got {seg!r}")
    physics = _physics("study.physics", st.get("physics", {}))
    return Study(name, description, tuple(cases), controllers, seeds, wave_seed, noise_seed, workers,
                 run_figures, experiment, compare, figures,
                 Path(base_dir) if base_dir else Path.cwd(), source, dict(data), physics)


def _physics(key: str, table) -> Dict[str, str]:
    """A [physics] table (orchestrator.scenario), checked on its own."""
    if not isinstance(table, dict):
        raise StudyError(f"{key} must be a table, got {table!r}")
    _only(table, sc._SECTIONS["physics"], key)
    try:
        sc.physics_of({"physics": table})
    except ScenarioError as exc:
        raise StudyError(f"{key}: {exc}") from None
    return dict(table)


def _controllers(table) -> Dict[str, Controller]:
    if not isinstance(table, dict) or not table:
        raise StudyError("study.controllers must be a table of controller name -> scenario file, "
                         f"got {table!r}")
    out = {}
    for name, spec in table.items():
        key = f"study.controllers.{name}"
        if not sc._INSTANCE.match(name):
            raise StudyError(f"{key}: controller names are identifiers (letters, digits, _), got {name!r}")
        if isinstance(spec, str):
            spec = {"scenario": spec}
        if not isinstance(spec, dict):
            raise StudyError(f"{key} must be a scenario file name or a table, got {spec!r}")
        _only(spec, _CONTROLLER_KEYS, key)
        scen = spec.get("scenario")
        if not isinstance(scen, str) or not scen:
            raise StudyError(f"{key}.scenario must be a file name (with {{case}}), got {scen!r}")
        label = spec.get("label", LABELS.get(name, name))
        if not isinstance(label, str) or not label:
            raise StudyError(f"{key}.label must be a non-empty string, got {label!r}")
        params = spec.get("parameters", {})
        if not isinstance(params, dict) or not all(isinstance(v, dict) for v in params.values()):
            raise StudyError(f"{key}.parameters must be a table of instance -> {{parameter = value}}, "
                             f"got {params!r}")
        for inst, values in params.items():
            for pname, value in values.items():
                if not isinstance(value, (bool, int, float, str)) or (
                        isinstance(value, float) and not math.isfinite(value)):
                    raise StudyError(f"{key}.parameters.{inst}.{pname} must be a finite number, a bool "
                                     f"or a string, got {value!r}")
        out[name] = Controller(name, scen, label, {k: dict(v) for k, v in params.items()},
                               _physics(f"{key}.physics", spec.get("physics", {})))
    return out


def _compare(items, controllers) -> Tuple[Comparison, ...]:
    if items is None:
        return tuple(Comparison(c, b, f"{controllers[c].label} vs {controllers[b].label}")
                     for c, b in DEFAULT_COMPARE if c in controllers and b in controllers)
    if not isinstance(items, list):
        raise StudyError(f"study.compare must be an array of tables ([[study.compare]]), got {items!r}")
    out = []
    for i, item in enumerate(items, start=1):
        key = f"study.compare[{i}]"
        if not isinstance(item, dict):
            raise StudyError(f"{key} must be a table, got {item!r}")
        _only(item, _COMPARE_KEYS, key)
        for side in ("candidate", "baseline"):
            if item.get(side) not in controllers:
                raise StudyError(f"{key}.{side} must be one of the controllers {list(controllers)}, "
                                 f"got {item.get(side)!r}")
        c, b = item["candidate"], item["baseline"]
        if c == b:
            raise StudyError(f"{key}: candidate and baseline are the same controller {c!r}")
        label = item.get("label", f"{controllers[c].label} vs {controllers[b].label}")
        if not isinstance(label, str):
            raise StudyError(f"{key}.label must be a string, got {label!r}")
        out.append(Comparison(c, b, label))
    return tuple(out)


def _only(table, allowed, where: str) -> None:
    for key in table:
        if key not in allowed:
            full = f"{where}.{key}" if where else key
            raise StudyError(f"unknown study key {full!r} (allowed{' in ' + where if where else ''}: "
                             f"{list(allowed)})")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _int(key: str, value, minimum: int, maximum: int = sc.INT32_MAX) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not minimum <= value <= maximum:
        raise StudyError(f"{key} must be an integer in [{minimum}, {maximum}], got {value!r}")
    return value


def _seed_range(seeds: int, wave_seed: int, noise_seed: int) -> None:
    """Run i takes the seeds wave_seed + i and noise_seed + i: the last run's must still fit
    the FMUs' 32-bit Integer (orchestrator.scenario.INT32_MAX)."""
    for key, first in (("study.wave_seed", wave_seed), ("study.noise_seed", noise_seed)):
        if first + seeds - 1 > sc.INT32_MAX:
            raise StudyError(f"{key} = {first} with seeds = {seeds}: the last run's seed {first + seeds - 1} "
                             f"exceeds {sc.INT32_MAX} (the FMUs take seeds as 32-bit FMI Integers)")


# ---------------------------------------------------------------------------- selection and plan
def select(study: Study, controllers: Optional[Sequence[str]] = None, cases: Optional[Sequence[str]] = None,
           seeds: Optional[int] = None, workers: Optional[int] = None,
           experiment: Optional[Dict[str, Any]] = None) -> Study:
    """The same study restricted to some controllers and cases, with another number of
    seeds or workers, or further experiment overrides (the command line's options)."""
    ctrl = dict(study.controllers)
    if controllers is not None:
        unknown = [c for c in controllers if c not in ctrl]
        if unknown:
            raise StudyError(f"unknown controller(s) {unknown}; the study has {list(ctrl)}")
        ctrl = {c: ctrl[c] for c in controllers}
    chosen_cases = study.cases
    if cases is not None:
        unknown = [c for c in cases if c not in study.cases]
        if unknown:
            raise StudyError(f"unknown case(s) {unknown}; the study has {list(study.cases)}")
        chosen_cases = tuple(c for c in study.cases if c in cases)
    exp = dict(study.experiment)
    if experiment:
        _only(experiment, EXPERIMENT_KEYS, "experiment override")
        exp.update(experiment)
    compare = tuple(c for c in study.compare if c.candidate in ctrl and c.baseline in ctrl)
    figures = {k: v for k, v in study.figures.items()
               if k == "segment" or v in chosen_cases}
    if seeds is not None:
        _seed_range(_int("seeds", seeds, 1, MAX_SEEDS), study.wave_seed, study.noise_seed)
    return Study(study.name, study.description, tuple(chosen_cases), ctrl,
                 _int("seeds", seeds, 1) if seeds is not None else study.seeds,
                 study.wave_seed, study.noise_seed,
                 _int("workers", workers, 1) if workers is not None else study.workers,
                 study.run_figures, exp, compare, figures, study.base_dir, study.source, study.data,
                 study.physics)


def plan(study: Study) -> List[RunSpec]:
    """Every run of the study; raises :class:`StudyError` naming every scenario file that is
    missing."""
    runs, missing = [], []
    for name, ctrl in study.controllers.items():
        for case in study.cases:
            path = ctrl.path(study.base_dir, case)
            if not path.is_file():
                missing.append(f"{name} / {case}: {path}")
                continue
            for i in range(study.seeds):
                runs.append(RunSpec(name, case, i, study.wave_seed + i, study.noise_seed + i, path.resolve()))
    if missing:
        raise StudyError("scenario file(s) of the requested runs do not exist:\n  " + "\n  ".join(missing)
                         + "\n(select the controllers and cases to run, e.g. --controllers cpd,ff)")
    return runs


def scenario_data(study: Study, spec: RunSpec, fmu_paths: Optional[Dict[str, Path]] = None) -> Dict[str, Any]:
    """The TOML data of one run: the controller's scenario file with the case as sea state,
    the run's seeds, the study's experiment overrides and the controller's parameter
    overrides and the study's and controller's [physics]; FMU model identifiers replaced by the paths in ``fmu_paths`` (if given)."""
    data = copy.deepcopy(read_toml(spec.scenario_path, "scenario", StudyError))
    data["name"] = spec.key
    data.setdefault("sea", {})
    data["sea"]["state"] = spec.case
    data["sea"]["seed"] = spec.sea_seed
    data.setdefault("noise", {})["seed"] = spec.noise_seed
    data.setdefault("experiment", {}).update(study.experiment)
    physics = {**study.physics, **study.controllers[spec.controller].physics}
    if physics:
        data.setdefault("physics", {}).update(physics)
    fmus = data.get("fmus")
    if not isinstance(fmus, dict):
        raise StudyError(f"{spec.scenario_path}: missing section [fmus]")
    for inst, values in study.controllers[spec.controller].parameters.items():
        if inst not in fmus or not isinstance(fmus[inst], dict):
            raise StudyError(f"study.controllers.{spec.controller}.parameters: scenario {spec.scenario_path} "
                             f"has no instance {inst!r}; its instances: {list(fmus)}")
        fmus[inst].setdefault("parameters", {}).update(values)
    for inst, entry in fmus.items():
        fmu = entry.get("fmu") if isinstance(entry, dict) else None
        if not isinstance(fmu, str):
            continue
        if _is_path(fmu):
            p = Path(fmu).expanduser()
            entry["fmu"] = str(p if p.is_absolute() else (spec.scenario_path.parent / p).resolve())
        elif fmu_paths is not None and fmu in fmu_paths:
            entry["fmu"] = str(fmu_paths[fmu])
    return data


def parse_run(spec: RunSpec, data: Dict[str, Any]) -> sc.Scenario:
    return sc.parse(data, default_name=spec.key, base_dir=spec.scenario_path.parent, source=spec.scenario_path)


def _is_path(spec: str) -> bool:
    return spec.endswith(".fmu") or "/" in spec or "\\" in spec


def fmu_names(study: Study, runs: Sequence[RunSpec]) -> List[str]:
    """The model identifiers (FMUs of this project) the runs use."""
    names = set()
    seen = set()
    for spec in runs:
        if (spec.controller, spec.case) in seen:
            continue
        seen.add((spec.controller, spec.case))
        for entry in scenario_data(study, spec).get("fmus", {}).values():
            fmu = entry.get("fmu") if isinstance(entry, dict) else None
            if isinstance(fmu, str) and not _is_path(fmu):
                names.add(fmu)
    return sorted(names)


def fmu_source_hash(path: Path) -> Optional[str]:
    """The source hash recorded in an FMU built by :mod:`components.fmi.build`."""
    try:
        with zipfile.ZipFile(path) as z:
            return z.read("resources/source_hash.txt").decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


def prepare_fmus(names: Sequence[str], out_dir: Path, fmu_dir=None,
                 log: Optional[Callable[[str], None]] = None) -> Dict[str, Path]:
    """Build the FMUs ``names`` (missing or stale ones) and copy them into ``<out_dir>/fmus``."""
    from components.fmi import build

    built = build.ensure_built(names, fmu_dir, log=log)
    dest = Path(out_dir) / "fmus"
    dest.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, path in built.items():
        target = dest / f"{name}.fmu"
        if not target.exists() or fmu_source_hash(target) != fmu_source_hash(path) \
                or target.stat().st_size != path.stat().st_size:
            tmp = target.with_suffix(".fmu.tmp")
            shutil.copyfile(path, tmp)
            os.replace(tmp, target)
        out[name] = target.resolve()
    return out


# ---------------------------------------------------------------------------- running
def run_one(task: Dict[str, Any]) -> Dict[str, Any]:
    """Run one scenario (a worker's job; top level so that "spawn" workers can import it).
    Never raises: an exception becomes status "error" with its message."""
    t0 = time.perf_counter()
    out_dir = Path(task["out_dir"])
    base = {"key": task["key"], "folder": str(out_dir)}
    try:
        from .run import run

        scenario = sc.parse(task["data"], default_name=task["key"], base_dir=Path(task["base_dir"]),
                            source=Path(task["source"]))
        outcome = run(scenario, out_dir=out_dir, quiet=True, figures=task["figures"], log=None)
        res = outcome.result
        return {**base, "status": res.status, "message": res.message, "signal": res.signal,
                "failed_instance": res.failed_instance, "failed_time": res.failed_time,
                "wall_s": time.perf_counter() - t0, "loop_s": res.wall.get("loop"),
                "loop_cpu_s": res.wall.get("loop_cpu"), "pid": os.getpid()}
    except Exception as exc:   # noqa: BLE001 - any failure of one run must not stop the study
        return {**base, "status": "error", "message": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(), "wall_s": time.perf_counter() - t0, "pid": os.getpid()}


@dataclass
class StudyOutcome:
    study: Study
    out_dir: Path
    runs: List[Dict[str, Any]]
    wall_s: float
    report_files: List[Path] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(r["status"] in ("ok", "reused") for r in self.runs)


def _reusable(folder: Path, record: Dict[str, Any]) -> bool:
    try:
        previous = json.loads((folder / "run.json").read_text())
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    return (summary.get("status") == "ok" and previous.get("scenario") == record["scenario"]
            and previous.get("fmu_hashes") == record["fmu_hashes"] and (folder / "timeseries.csv").is_file())


def run_study(study: Study, out_dir=None, fmu_dir=None, reuse: bool = False, quiet: bool = True,
              algorithm: Optional[str] = None, report: bool = True,
              log: Optional[Callable[[str], None]] = None) -> StudyOutcome:
    """Run every planned run of ``study`` (module docstring) and write the report.

    Study errors (format, missing scenario files, scenario or system errors of any run)
    raise :class:`StudyError` / ``ValueError`` before any run starts."""
    say = log if (log is not None and not quiet) else (lambda m: None)
    t_start = time.perf_counter()
    if algorithm is not None:
        study = select(study, experiment={"algorithm": algorithm})
    out = Path(out_dir) if out_dir is not None else Path("results") / study.name
    runs = plan(study)
    names = fmu_names(study, runs)
    from .run import check_folder

    check_folder(out, "study folder", StudyError)
    fmu_paths = prepare_fmus(names, out, fmu_dir, log=say)
    hashes = {n: fmu_source_hash(p) for n, p in fmu_paths.items()}

    # Check every (controller, case) scenario against the FMUs before any run starts.
    from .system import build_system

    checked = set()
    tasks = []
    for spec in runs:
        data = scenario_data(study, spec, fmu_paths)
        scenario = parse_run(spec, data)
        if (spec.controller, spec.case) not in checked:
            build_system(scenario, log=None)
            checked.add((spec.controller, spec.case))
        folder = out / "runs" / spec.key
        record = {"controller": spec.controller, "case": spec.case, "seed_index": spec.seed_index,
                  "sea_seed": spec.sea_seed, "noise_seed": spec.noise_seed,
                  "scenario_file": str(spec.scenario_path), "scenario": scenario.data, "fmu_hashes": hashes}
        tasks.append((spec, record, {"key": spec.key, "data": scenario.data, "base_dir": str(spec.scenario_path.parent),
                                     "source": str(spec.scenario_path), "out_dir": str(folder),
                                     "figures": study.run_figures}))

    results: Dict[str, Dict[str, Any]] = {}
    todo = []
    for spec, record, task in tasks:
        folder = Path(task["out_dir"])
        if reuse and _reusable(folder, record):
            results[spec.key] = {"key": spec.key, "folder": str(folder), "status": "reused", "message": ""}
        else:
            if folder.exists():
                shutil.rmtree(folder)
            folder.mkdir(parents=True)
            (folder / "run.json").write_text(json.dumps(record, indent=2) + "\n")
            todo.append(task)
    say(f"{study.name}: {len(tasks)} runs ({len(tasks) - len(todo)} reused), {min(study.workers, max(len(todo), 1))} "
        f"worker(s)")
    todo.sort(key=lambda t: -_COST.get(t["key"].split("_")[0], 2.0))
    try:
        _execute(todo, study.workers, results, say)
    except KeyboardInterrupt:
        # Keep what finished: the manifest lists the rest as "not run" (python -m
        # orchestrator.report can still write the report, --reuse resumes).
        manifest = _manifest(study, out, tasks, results, time.perf_counter() - t_start, hashes)
        _write_manifest(out, manifest)
        raise

    wall = time.perf_counter() - t_start
    manifest = _manifest(study, out, tasks, results, wall, hashes)
    _write_manifest(out, manifest)
    outcome = StudyOutcome(study, out, manifest["runs"], wall)
    if report:
        from . import report as report_mod

        outcome.report_files = report_mod.write_report(out)
        say(f"report in {out / 'report.md'}")
    return outcome


def _ignore_sigint() -> None:
    """Pool worker initialiser: an idle worker ignores SIGINT (Ctrl-C reaches the whole
    process group); a running one stops its run between two steps (the master's handler),
    which then comes back with status "interrupted"."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _execute(todo: List[Dict[str, Any]], workers: int, results: Dict[str, Dict[str, Any]], say) -> None:
    """Run ``todo`` into ``results``. A run that comes back "interrupted" (SIGINT or SIGTERM
    in its process) or Ctrl-C in this one stops the study: no further run starts, the runs
    in progress (interrupted too when the signal reached the process group) are waited for
    and recorded, then KeyboardInterrupt is raised."""
    total = len(todo)
    if not todo:
        return
    if workers == 1:
        for i, task in enumerate(todo, start=1):
            results[task["key"]] = r = run_one(task)
            say(f"[{i}/{total}] {task['key']}: {r['status']} ({r['wall_s']:.1f} s) {r.get('message', '')}")
            if r["status"] == "interrupted":
                raise StudyInterrupted(r["message"], r.get("signal"))
        return
    pending = list(todo)
    for attempt in (1, 2):   # a crashed worker breaks the pool: the runs it took down get one more try
        if not pending:
            return
        with ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=get_context("spawn"),
                                 initializer=_ignore_sigint) as pool:
            futures = {pool.submit(run_one, task): task for task in pending}
            interrupted = False
            try:
                for fut in as_completed(futures):
                    task = futures[fut]
                    try:
                        r = fut.result()
                    except BrokenProcessPool:
                        continue
                    results[task["key"]] = r
                    say(f"[{len(results)}/{total}] {task['key']}: {r['status']} ({r['wall_s']:.1f} s) "
                        f"{r.get('message', '')}")
                    if r["status"] == "interrupted":
                        interrupted = True
                        break
            except KeyboardInterrupt:
                interrupted = True
            if interrupted:
                _collect_after_interrupt(pool, futures, results, say)
                raise StudyInterrupted("study interrupted")
        pending = [t for t in pending if t["key"] not in results]
        if pending and attempt == 1:
            say(f"a worker process died; retrying {len(pending)} run(s) in a new pool")
    for task in pending:
        results[task["key"]] = {"key": task["key"], "folder": task["out_dir"], "status": "error",
                                "message": "the worker process running it died (twice)"}


def _collect_after_interrupt(pool, futures, results, say, timeout: float = 60.0) -> None:
    """Cancel the runs not started, ask the ones in progress to stop (SIGINT to the
    workers: their runs end "interrupted" at the next step; idle workers ignore it), wait
    for them (up to ``timeout``; a second Ctrl-C gives up) and record what they return."""
    import signal

    from concurrent.futures import FIRST_COMPLETED, wait

    for fut in futures:
        fut.cancel()
    # Futures already handed to the pool's queue cannot be cancelled: their runs start and
    # are stopped by the next SIGINT, so the workers get one every half second.
    running = {f for f in futures if not f.cancelled() and futures[f]["key"] not in results}
    deadline = time.monotonic() + timeout
    try:
        while running and time.monotonic() < deadline:
            for pid in list(getattr(pool, "_processes", None) or {}):
                try:
                    os.kill(pid, signal.SIGINT)
                except OSError:
                    pass
            done, running = wait(running, timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    r = fut.result()
                except Exception:   # noqa: BLE001 - a broken pool: nothing to record
                    continue
                results[futures[fut]["key"]] = r
                say(f"{futures[fut]['key']}: {r['status']} {r.get('message', '')}")
    except KeyboardInterrupt:
        pass


def _write_manifest(out: Path, manifest: Dict[str, Any]) -> None:
    from .observers import write_atomic

    write_atomic(out / "study.json", json.dumps(manifest, indent=2, default=str) + "\n")


def _manifest(study: Study, out: Path, tasks, results, wall: float, hashes) -> Dict[str, Any]:
    from .observers import versions

    runs = []
    for spec, record, task in tasks:
        r = results.get(spec.key, {"status": "not run", "message": ""})
        runs.append({"key": spec.key, "controller": spec.controller, "case": spec.case,
                     "seed_index": spec.seed_index, "sea_seed": spec.sea_seed, "noise_seed": spec.noise_seed,
                     "scenario_file": str(spec.scenario_path),
                     "folder": str(Path("runs") / spec.key), "status": r["status"],
                     "message": r.get("message", ""), "wall_s": r.get("wall_s"),
                     "loop_cpu_s": r.get("loop_cpu_s"), "traceback": r.get("traceback")})
    return {
        "name": study.name, "description": study.description,
        "source": str(study.source) if study.source else None,
        "study": study.data.get("study", {}),
        "cases": list(study.cases), "seeds": study.seeds, "wave_seed": study.wave_seed,
        "noise_seed": study.noise_seed, "workers": study.workers, "experiment_overrides": study.experiment,
        "physics": study.physics,
        "controllers": {n: {"scenario": c.scenario, "label": c.label, "parameters": c.parameters,
                            "physics": c.physics}
                        for n, c in study.controllers.items()},
        "compare": [asdict(c) for c in study.compare],
        "figures": study.figures,
        "fmu_hashes": hashes,
        "wall_s": wall, "cpu_count": os.cpu_count(),
        "versions": versions(),
        "runs": runs,
    }


# ---------------------------------------------------------------------------- command line
def cli_run(path, out=None, quiet=False, fmu_dir=None, algorithm=None, controllers=None, cases=None,
            seeds=None, workers=None, reuse=False, experiment=None) -> int:
    """Run a study file from the command line; exit status as :mod:`orchestrator.cli`
    (SIGTERM stops the study as Ctrl-C does, exit 143)."""
    import signal
    import threading

    log = lambda m: print(m, file=sys.stderr)   # noqa: E731
    received: List[int] = []

    def on_term(signum, frame):
        received.append(signum)
        raise StudyInterrupted("study interrupted", signum)

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, on_term) if main else None
    try:
        return _cli_run(path, out, quiet, fmu_dir, algorithm, controllers, cases, seeds, workers, reuse,
                        experiment, log, received)
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


def _cli_run(path, out, quiet, fmu_dir, algorithm, controllers, cases, seeds, workers, reuse, experiment,
             log, received) -> int:
    import signal

    try:
        study = select(load(path), controllers=controllers, cases=cases, seeds=seeds, workers=workers,
                       experiment=experiment)
        outcome = run_study(study, out_dir=out, fmu_dir=fmu_dir, reuse=reuse, quiet=quiet,
                            algorithm=algorithm, log=log)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        sig = getattr(exc, "signal", None) or (received[0] if received else signal.SIGINT)
        print(f"interrupted by {signal.Signals(sig).name}: no further run started; study.json records "
              f"every run's status (--reuse resumes)", file=sys.stderr)
        return 128 + sig
    bad = [r for r in outcome.runs if r["status"] not in ("ok", "reused")]
    print(f"{study.name}: {len(outcome.runs)} runs in {outcome.wall_s:.0f} s wall "
          f"({len(bad)} not ok); report in {outcome.out_dir / 'report.md'}")
    for r in bad:
        print(f"  {r['key']}: {r['status']}: {r['message']}", file=sys.stderr)
    return 0 if not bad else 1


def _csv(text: Optional[str]) -> Optional[List[str]]:
    return None if text is None else [s.strip() for s in text.split(",") if s.strip()]


def main(argv: Optional[List[str]] = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m orchestrator.study", description="Run a study file (module docstring).")
    p.add_argument("study", type=Path)
    p.add_argument("--out", type=Path, default=None, help="output folder (default results/<name>/)")
    p.add_argument("--controllers", default=None, help="comma-separated subset of the study's controllers")
    p.add_argument("--cases", default=None, help="comma-separated subset of the study's cases")
    p.add_argument("--seeds", type=int, default=None, help="number of seeds M")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: the study's)")
    p.add_argument("--stop", type=float, default=None, help="override experiment.stop (s)")
    p.add_argument("--warmup", type=float, default=None, help="override experiment.warmup (s)")
    p.add_argument("--reuse", action="store_true", help="keep runs already done with the same scenario and FMUs")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--fmu-dir", type=Path, default=None)
    a = p.parse_args(argv)
    experiment = {k: v for k, v in (("stop", a.stop), ("warmup", a.warmup)) if v is not None}
    return cli_run(a.study, out=a.out, quiet=a.quiet, fmu_dir=a.fmu_dir, controllers=_csv(a.controllers),
                   cases=_csv(a.cases), seeds=a.seeds, workers=a.workers, reuse=a.reuse, experiment=experiment)


if __name__ == "__main__":
    sys.exit(main())
