"""The study's plan: the study file's format, its checks, the selection of the command
line's options, and the list of runs (controller x case x seed) with each run's scenario.
A study is the paper's matrix of sea states x controllers (Section "Results") over many
wave-phase and noise seeds; :mod:`orchestrator.study.execution` runs the plan on Dask and
:mod:`orchestrator.study.report` writes the report.

A study file is a TOML file with a ``[study]`` table (``python -m orchestrator run FILE``
recognises it by that table)::

    name = "paper"                  # optional, default: the file's stem; the report folder
    description = "..."             # is results/<name>/ unless --out says otherwise

    [study]
    cases = ["W1", "W2", "W3"]      # required: sea states; each run's sea.state is its case
                                    #   (another name, e.g. "wind" with ff_{case}.toml, is a
                                    #   label when that file sets its own [sea]: a state, a
                                    #   spectrum or a record)
    seeds = 4                       # optional, default 1: M runs per case and controller
    wave_seed = 1                   # optional, default 1: run i (0-based) has sea.seed =
    noise_seed = 2                  #   wave_seed + i and noise.seed = noise_seed + i, the same
                                    #   for every controller (comparisons are paired by seed)
    workers = 2                     # optional, default: the number of cores (local cluster)
    scheduler = "tcp://host:8786"   # optional: submit to this running Dask scheduler instead
                                    #   of a local cluster (--scheduler overrides it)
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

Running: :mod:`orchestrator.study.execution` (the FMUs are built once on the client and
travel to the Dask workers by content hash; each run's folder and study.json are written
as each run completes).

Selecting (``controllers=``, ``cases=``): only the selected runs are planned, and only
their scenario files must exist; a requested one that is missing stops the study before
anything runs, naming every missing file.
"""
from __future__ import annotations

import copy
import hashlib
import math
import os
import re
import shutil
import tomllib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from components.limits import STUDY_WORKERS
from components.waves.spectrum import BUOY_CASES

from .. import keys, scenario as sc
from ..scenario import ScenarioError, name_and_description, read_toml

MAX_SEEDS = 100_000      # runs per case and controller (the plan is built in memory)
EXPERIMENT_KEYS = keys.sections(keys.SCENARIO_KEYS)["experiment"]
_KEYS = keys.sections(keys.STUDY_KEYS)      # the study file's keys, declared in orchestrator.keys
_STUDY_KEYS = _KEYS["study"]
_CONTROLLER_KEYS = _KEYS["study.controllers.<name>"]
_COMPARE_KEYS = _KEYS["study.compare[]"]
_FIGURE_KEYS = _KEYS["study.figures"]
LABELS = {"cpd": "C-PD", "ff": "FF", "nmpc": "NMPC"}
DEFAULT_COMPARE = (("nmpc", "ff"), ("ff", "cpd"), ("nmpc", "cpd"))
# Relative cost of one run by controller (scheduling order only: the longest start first).
COST = {"nmpc": 10.0, "ff": 2.5, "cpd": 1.0}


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
    scheduler: Optional[str] = None                 # a Dask scheduler's address, None: local
    overrides: Dict[str, Any] = field(default_factory=dict)  # --set: scenario key -> value, every run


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
    _only(data, _KEYS[""], "")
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
    workers = _int("study.workers", st.get("workers", min(os.cpu_count() or 1, STUDY_WORKERS)), minimum=1,
                   maximum=STUDY_WORKERS)
    scheduler = _scheduler("study.scheduler", st.get("scheduler"))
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
                 Path(base_dir) if base_dir else Path.cwd(), source, dict(data), physics, scheduler)


def _scheduler(key: str, value) -> Optional[str]:
    """A Dask scheduler address ("tcp://host:port", "host:port", "tls://host:port", or
    another Dask transport's "scheme://...") or None."""
    if value is None:
        return None
    usage = f"{key} must be a Dask scheduler address such as \"tcp://10.0.0.5:8786\", got {value!r}"
    if not isinstance(value, str) or not value.strip() or any(c.isspace() for c in value.strip()):
        raise StudyError(usage)
    value = value.strip()
    scheme, sep, rest = value.partition("://")
    if not sep:
        scheme, rest = "tcp", value
    if scheme in ("tcp", "tls"):
        host, colon, port = rest.rpartition(":")
        if not colon or not host.strip("[]") or "/" in rest:
            raise StudyError(f"{usage} (no HOST:PORT)")
        if not port.isdigit() or not 0 < int(port) < 65536:
            raise StudyError(f"{usage} (the port {port!r} is not a number in 1..65535)")
    elif not re.fullmatch(r"[a-z][a-z0-9+.-]*", scheme) or not rest:
        raise StudyError(usage)
    return value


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
# Scenario keys a study sets in each run itself (its cases and seeds): not for --set.
STUDY_OWNED = {"name": "each run's name is its key", "sea.state": "each run's sea state is its case (--cases)",
               "sea.seed": "each run's seeds are the study's (--seeds, study.wave_seed)",
               "noise.seed": "each run's seeds are the study's (--seeds, study.noise_seed)"}


def select(study: Study, controllers: Optional[Sequence[str]] = None, cases: Optional[Sequence[str]] = None,
           seeds: Optional[int] = None, workers: Optional[int] = None,
           experiment: Optional[Dict[str, Any]] = None, scheduler: Optional[str] = None,
           overrides=None) -> Study:
    """The same study restricted to some controllers and cases, with another number of
    seeds or workers, another scheduler, further experiment overrides, or scenario keys set
    in every run (``overrides``: ``--set KEY=VALUE``, orchestrator.overrides; checked with
    each run's scenario before any run starts) (the command line's options)."""
    from ..overrides import normalise
    pairs = normalise(overrides or {})
    for key, _ in pairs:
        if key in STUDY_OWNED:
            raise StudyError(f"--set {key}: the study sets it in every run: {STUDY_OWNED[key]}")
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
                 _int("workers", workers, 1, STUDY_WORKERS) if workers is not None else study.workers,
                 study.run_figures, exp, compare, figures, study.base_dir, study.source, study.data,
                 study.physics,
                 _scheduler("scheduler", scheduler) if scheduler is not None else study.scheduler,
                 {**study.overrides, **dict(pairs)})


def plan(study: Study) -> List[RunSpec]:
    """Every run of the study; raises :class:`StudyError` naming every scenario file that is
    missing."""
    runs, missing = [], []
    for name, ctrl in study.controllers.items():
        for case in study.cases:
            path = ctrl.path(study.base_dir, case)
            if not path.is_file():
                missing.append(f"{name} / {case}: {_shown(path)}")
                continue
            for i in range(study.seeds):
                runs.append(RunSpec(name, case, i, study.wave_seed + i, study.noise_seed + i, path.resolve()))
    if missing:
        raise StudyError("scenario file(s) of the requested runs do not exist:\n  " + "\n  ".join(missing)
                         + "\n(select the controllers and cases to run, e.g. --controllers cpd,ff)")
    return runs


OWN_SEA_KEYS = ("state", "spectrum", "record")   # [sea] keys that make a file's sea its own


def _shown(path: Path) -> Path:
    """A path as messages name it: relative to the working folder where it lies below it."""
    try:
        return Path(path).resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        return Path(path).resolve()


def case_is_label(study: Study, spec: RunSpec, data: Dict[str, Any]) -> bool:
    """Whether the run's case only names its scenario file: a case that is not one of Table I's
    sea states (W1-W3), for a controller whose scenario file is chosen by the case (``{case}``
    in its name), whose file sets a sea of its own (``[sea]`` ``state``, e.g. ``ff_wind.toml``'s
    JONSWAP sea, or a ``spectrum`` or ``record`` file). Then the run's sea is the file's; any
    other case is the run's sea state (one that the WaveField does not take is refused,
    :func:`_check_case`)."""
    sea = data.get("sea")
    return (spec.case not in BUOY_CASES and "{case}" in study.controllers[spec.controller].scenario
            and isinstance(sea, dict) and any(sea.get(k) for k in OWN_SEA_KEYS))


def _check_case(study: Study, spec: RunSpec) -> None:
    """A case that is neither a sea state of the WaveField nor a label (:func:`case_is_label`)
    is refused naming the file and what it lacks (the WaveField would refuse 'sea_state')."""
    from components.waves.field import SEA_STATES
    if spec.case in SEA_STATES:
        return
    template = study.controllers[spec.controller].scenario
    where = f"study case {spec.case!r} (controller {spec.controller!r}, {_shown(spec.scenario_path)})"
    if "{case}" not in template:
        raise StudyError(f"{where}: not one of Table I's sea states {', '.join(BUOY_CASES)}, and the "
                         f"controller's file {template!r} has no {{case}} in its name, so the case would be "
                         "the run's sea state, which the WaveField's sea_state does not take: name the file "
                         f"by the case (e.g. \"{spec.controller}_{{case}}.toml\", one file per case, each with "
                         f"its own [sea]) or use one of {', '.join(BUOY_CASES)}")
    raise StudyError(f"{where}: not one of Table I's sea states {', '.join(BUOY_CASES)}, so the case is "
                     "a label and the file must set its own sea, but its [sea] has none of "
                     f"{', '.join(OWN_SEA_KEYS)}: give it one (state = \"JONSWAP\" with the WaveField's "
                     "Hs, Tp and gamma, spectrum = \"FILE\" or record = \"FILE\"; "
                     "docs/guide/own-seas-study.md)")


def scenario_data(study: Study, spec: RunSpec, fmu_paths: Optional[Dict[str, Path]] = None) -> Dict[str, Any]:
    """The TOML data of one run: the controller's scenario file with the case as sea state
    (unless the case is a label, :func:`case_is_label`), the run's seeds, the study's
    experiment overrides and the controller's parameter overrides and the study's and
    controller's [physics], then the ``--set`` overrides; FMU model identifiers replaced by
    the paths in ``fmu_paths`` (if given)."""
    data = copy.deepcopy(read_toml(spec.scenario_path, "scenario", StudyError))
    data["name"] = spec.key
    data.setdefault("sea", {})
    if not case_is_label(study, spec, data):
        _check_case(study, spec)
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
    if study.overrides:
        from ..overrides import apply
        data = apply(data, study.overrides)
        fmus = data.get("fmus")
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




def fmu_content_hash(path: Path) -> str:
    """SHA-256 of an FMU file's bytes: the key under which workers cache it."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def run_record(spec: RunSpec, scenario: sc.Scenario, hashes: Dict[str, Optional[str]]) -> Dict[str, Any]:
    """What a run is (its run.json): the plan's entry, the resolved scenario, the FMU sources."""
    return {"controller": spec.controller, "case": spec.case, "seed_index": spec.seed_index,
            "sea_seed": spec.sea_seed, "noise_seed": spec.noise_seed,
            "scenario_file": str(spec.scenario_path), "scenario": scenario.data, "fmu_hashes": hashes}


def task(study: Study, spec: RunSpec, fmu_paths: Dict[str, Path], run_dir: Path) -> Dict[str, Any]:
    """The self-contained job of one run (a worker's input: plain data, no file of the
    client's but the FMUs, which travel by content hash): the scenario's data with every
    FMU named by its model identifier, and the FMUs' hashes."""
    data = scenario_data(study, spec, fmu_paths)
    by_path = {str(p): name for name, p in fmu_paths.items()}
    fmus = {}
    for inst, entry in data.get("fmus", {}).items():
        f = entry.get("fmu") if isinstance(entry, dict) else None
        if isinstance(f, str) and f in by_path:
            fmus[inst] = by_path[f]
    return {"key": spec.key, "data": data, "base_dir": str(spec.scenario_path.parent),
            "source": str(spec.scenario_path), "out_dir": str(run_dir), "figures": study.run_figures,
            "fmus": fmus, "cost": COST.get(spec.controller, 2.0)}
