"""Every key of a scenario file and of a study file, declared once: its type, default, unit and
meaning.

The scenario parser (:mod:`orchestrator.scenario`) and the study parser
(:mod:`orchestrator.study.planning`) take their allowed keys and the checks of the plain-valued
ones from these tables, so an override given on the command line is checked exactly like the
same key in a file, and the scenario reference (``docs/reference/scenario.md``) is generated
from them. A key's ``type`` is one of :data:`TYPES`; ``check`` applies the type's check (and a
declared range or set of choices) and returns the value, raising :class:`ValueError` with a
message that names the key.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Dict, Optional, Sequence, Tuple

from components.waves import physics as _physics

# An FMI 2.0 Integer is a 32-bit C int (fmi2Integer): a seed goes through one.
INT32_MAX = 2 ** 31 - 1

TYPES = ("number", "integer", "seed", "boolean", "string", "choice", "list of strings",
         "list of numbers", "table", "array of tables")


@dataclass(frozen=True)
class Key:
    """One key of a file section (``section`` "" for a top-level key).

    ``default`` is the value used when the key is absent, or None when there is none to state
    (``default_doc`` then says what happens: "required", "the FMU's own", ...). ``minimum`` /
    ``exclusive_minimum`` bound a number; ``choices`` are the allowed values of a choice.
    """

    section: str
    name: str
    type: str
    meaning: str
    default: Any = None
    default_doc: str = ""
    unit: str = ""
    choices: Tuple[Any, ...] = ()
    minimum: Optional[float] = None
    exclusive_minimum: Optional[float] = None

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f"key {self.path}: type {self.type!r} is not one of {TYPES}")
        if self.type == "choice" and not self.choices:
            raise ValueError(f"key {self.path}: a choice needs its choices")

    @property
    def path(self) -> str:
        return f"{self.section}.{self.name}" if self.section else self.name

    def default_text(self) -> str:
        """The default as the reference shows it."""
        if self.default_doc:
            return self.default_doc
        if self.default is None:
            return "none"
        if isinstance(self.default, bool):
            return "true" if self.default else "false"
        if isinstance(self.default, str):
            return f'"{self.default}"'
        return repr(self.default)

    def type_text(self) -> str:
        if self.type == "choice":
            return " \\| ".join(f'"{c}"' for c in self.choices)
        return self.type

    def check(self, value: Any, where: str = "") -> Any:
        """``value`` checked against the declaration (``where``: the key's name in messages,
        default its path)."""
        key = where or self.path
        kind = self.type
        if kind == "number":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{key} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{key} must be finite, got {value!r}")
            value = float(value)
            if self.exclusive_minimum is not None and not value > self.exclusive_minimum:
                raise ValueError(f"{key} must be > {self.exclusive_minimum:g}, got {value!r}")
            if self.minimum is not None and not value >= self.minimum:
                raise ValueError(f"{key} must be >= {self.minimum:g}, got {value!r}")
            return value
        if kind == "integer":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{key} must be an integer, got {value!r}")
            if self.minimum is not None and value < self.minimum:
                raise ValueError(f"{key} must be >= {self.minimum:g}, got {value!r}")
            return value
        if kind == "seed":
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= INT32_MAX:
                raise ValueError(f"{key} must be an integer in [0, {INT32_MAX}] (the FMUs take it as a "
                                 f"32-bit FMI Integer), got {value!r}")
            return value
        if kind == "boolean":
            if not isinstance(value, bool):
                raise ValueError(f"{key} must be true or false, got {value!r}")
            return value
        if kind == "string":
            if not isinstance(value, str) or not value:
                raise ValueError(f"{key} must be a non-empty string, got {value!r}")
            return value
        if kind == "choice":
            if isinstance(value, bool) or value not in self.choices:
                raise ValueError(f"{key} must be one of {list(self.choices)}, got {value!r}")
            return value
        if kind == "list of strings":
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise ValueError(f"{key} must be a list of strings, got {value!r}")
            return value
        if kind == "list of numbers":
            if not isinstance(value, list) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
                raise ValueError(f"{key} must be a list of finite numbers, got {value!r}")
            return value
        if kind == "table":
            if not isinstance(value, dict):
                raise ValueError(f"{key} must be a table, got {value!r}")
            return value
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise ValueError(f"{key} must be an array of tables ([[{key}]]), got {value!r}")
        return value


def _physics_keys() -> Tuple[Key, ...]:
    terms = tuple(
        Key("physics", term, "choice", f"the form of the {term.replace('_', ' ')} term in every model's "
            f"wave load (components/waves/physics.py); overrides the preset's", choices=tuple(forms),
            default_doc="the preset's")
        for term, forms in _physics.TERMS.items())
    return ((Key("physics", "preset", "choice", "the wave-load physics of the plant, the DSWP, the FF and the "
                 "NMPC alike: \"paper\" the printed equations; the others are listed in "
                 "components/waves/physics.py", default="paper", choices=tuple(_physics.PRESETS)),)
            + terms
            + (Key("physics", "predictor", "table", "terms of the predicted load only (the DSWP's, hence the "
                   "FF's and the NMPC's model), e.g. { drag = \"absolute\" }: a deliberate plant/model "
                   "mismatch", default_doc="none: the scenario's terms"),))


SCENARIO_KEYS: Tuple[Key, ...] = (
    Key("", "name", "string", "the run's name (its results folder is results/<name>/)",
        default_doc="the file's stem"),
    Key("", "description", "string", "what the scenario is", default_doc='""'),
    Key("experiment", "start", "number", "the first communication point t_0", default=0.0, unit="s"),
    Key("experiment", "stop", "number", "the last communication point (> start; stop - start a whole "
        "number of steps)", default_doc="required", unit="s"),
    Key("experiment", "step", "number", "the communication step h", default=0.1, unit="s",
        exclusive_minimum=0.0),
    Key("experiment", "warmup", "number", "the mission starts here (the wave record fills before it); the "
        "metrics use [warmup, stop]", default_doc="experiment.start", unit="s"),
    Key("experiment", "algorithm", "choice", "the master algorithm (docs/architecture.md, \"Master "
        "semantics\")", default="gauss-seidel", choices=("gauss-seidel", "jacobi")),
    Key("sea", "state", "string", "the sea: W1, W2, W3 (the measured buoy spectra of Table I) or JONSWAP "
        "(bound to every FMU's sea_state); or give sea.spectrum or sea.record instead",
        default_doc="absent: the FMUs' own (W1)"),
    Key("sea", "spectrum", "string", "a measured one-sided spectrum to synthesise the sea from, instead of "
        "sea.state: a CSV (its header names the units Hz and m^2/Hz), an NDBC spectral wave density "
        "file or a CDIP netCDF file (these two need the buoy extra); a path relative to the scenario's "
        "folder (orchestrator/measured_sea.py)", default_doc="none"),
    Key("sea", "spectrum_time", "string", "which spectrum of an NDBC or CDIP sea.spectrum, by its time "
        "stamp (UTC, \"2023-01-01 01:40\")", default_doc="required when the file holds several"),
    Key("sea", "record", "string", "a measured surface elevation record at the buoy (a CSV of time [s] "
        "and elevation [m], at least 1 Hz): the run's sea is the linear sea fitted to it, instead of "
        "sea.state; a path relative to the scenario's folder (orchestrator/measured_sea.py)",
        default_doc="none"),
    Key("sea", "seed", "seed", "the seed of the wave phases (bound to wave_seed)",
        default_doc="absent: the FMUs' own (1)"),
    Key("sea", "frequency_spacing", "choice", "how the component frequencies are placed where they are "
        "generated (JONSWAP, resampling)", choices=("uniform", "geometric", "random"),
        default_doc="absent: the FMUs' own (uniform)"),
    Key("sea", "scale_to_Hs", "boolean", "scale the sea so that 4 sqrt(m0) is Table I's Hs",
        default_doc="absent: the FMUs' own (false: as measured)"),
    Key("noise", "seed", "seed", "the seed of the sensor noise (bound to noise_seed)",
        default_doc="absent: the FMUs' own (2)"),
    Key("geometry", "buoy_distance", "number", "the older name of mission.start_x (the mission's start, and "
        "the vehicle's, down-wave of the buoy at x = 0): alone it sets mission.start_x, given with it the two "
        "must be equal", unit="m", default_doc="mission.start_x"),
    Key("geometry", "water_depth", "number", "the water depth d (bound to water_depth)", unit="m",
        exclusive_minimum=0.0, default_doc="absent: the FMUs' own (54)"),
    Key("mission", "depth", "number", "depth of the mission's start and end point, the square's lower side "
        "(its top side is at depth - side); the vehicle starts there at rest and the EKF's estimate with it "
        "(bound to start_depth and x0.depth)", default=8.0, unit="m", exclusive_minimum=0.0),
    Key("mission", "start_x", "number", "x of the mission's start and end point, i.e. its distance down-wave "
        "of the buoy at x = 0 (the paper's x_P); the vehicle and the EKF's estimate start there (bound to "
        "start_x and x0.x)", default=50.0, unit="m"),
    Key("mission", "side", "number", "the square's side: forward, up, back, down (bound to side)", default=5.0,
        unit="m", exclusive_minimum=0.0),
    Key("mission", "leg_duration", "number", "the time of one side, a whole number of steps: the mission "
        "lasts 4 leg_duration from experiment.warmup whatever experiment.stop (a shorter run is cut, never "
        "squeezed; bound to mission_duration = 4 leg_duration)", default=75.0, unit="s",
        exclusive_minimum=0.0),
    Key("output", "record", "list of strings", "the variables written to timeseries.csv, as "
        "\"<instance>.<variable or prefix>\"", default_doc="every output"),
    Key("metrics", "pose", "string", "the true pose the metrics use", default="vehicle.eta"),
    Key("metrics", "reference", "string", "the reference the pose is held against", default="reference.x_ref"),
    Key("metrics", "control", "string", "the generalised control mu (the power metric)", default="controller.mu"),
    Key("metrics", "solver", "string", "solver statistics outputs (NMPC), summarised",
        default="controller.stats"),
) + _physics_keys() + (
    Key("fmus.<instance>", "fmu", "string", "a model identifier of this project (built on demand) or a "
        "path to a .fmu file (relative to the scenario's folder)", default_doc="required"),
    Key("fmus.<instance>", "parameters", "table", "FMI parameter name -> float, int, bool or string",
        default_doc="{}"),
    Key("", "fmus", "table", "instance name -> [fmus.<instance>]; the order breaks ties of the "
        "Gauss-Seidel order", default_doc="required"),
    Key("", "connections", "array of tables", "[[connections]] from = \"<instance>.<output or prefix>\", "
        "to = \"<instance>.<input or prefix>\", paired element by element", default_doc="[]"),
    Key("connections[]", "from", "string", "an output or a prefix of outputs", default_doc="required"),
    Key("connections[]", "to", "string", "an input or a prefix of inputs", default_doc="required"),
)


def sections(keys: Sequence[Key]) -> Dict[str, Tuple[str, ...]]:
    """Section -> its key names, in declaration order ("" holds the top-level keys)."""
    out: Dict[str, Tuple[str, ...]] = {}
    for key in keys:
        out[key.section] = out.get(key.section, ()) + (key.name,)
    return out


def by_path(keys: Sequence[Key]) -> Dict[str, Key]:
    return {key.path: key for key in keys}


SCENARIO = by_path(SCENARIO_KEYS)


# ---------------------------------------------------------------------------- study files
# (orchestrator/study/planning.py checks them; the experiment and physics tables take the
# scenario's keys)
STUDY_KEYS: Tuple[Key, ...] = (
    Key("", "name", "string", "the study's name (its folder is results/<name>/)", default_doc="the file's stem"),
    Key("", "description", "string", "what the study is", default_doc='""'),
    Key("", "study", "table", "the study ([study] marks a file as a study)", default_doc="required"),
    Key("study", "cases", "list of strings", "sea states; each run's sea.state is its case (a name that is "
        "not W1-W3, with {case} in the controller's file name and a [sea] state, spectrum or record in that "
        "file, is a label)",
        default_doc="required"),
    Key("study", "seeds", "integer", "M: runs per case and controller", default=1, minimum=1),
    Key("study", "wave_seed", "integer", "run i (0-based) has sea.seed = wave_seed + i", default=1, minimum=0),
    Key("study", "noise_seed", "integer", "run i has noise.seed = noise_seed + i (comparisons are paired by "
        "seed)", default=2, minimum=0),
    Key("study", "workers", "integer", "processes of the local Dask cluster", minimum=1,
        default_doc="the number of cores"),
    Key("study", "scheduler", "string", "submit to this running Dask scheduler (\"tcp://host:8786\") "
        "instead of a local cluster; --scheduler overrides it", default_doc="none: a local cluster"),
    Key("study", "run_figures", "boolean", "draw each run's own figures", default=False),
    Key("study", "controllers", "table", "controller name -> scenario file with {case} (relative to the "
        "study file), or a table of the keys below", default_doc="required"),
    Key("study", "experiment", "table", "overrides of every run's [experiment] (its keys)", default_doc="{}"),
    Key("study", "physics", "table", "merged over every run's [physics] (its keys)", default_doc="{}"),
    Key("study", "compare", "array of tables", "paired comparisons, candidate against baseline",
        default_doc="nmpc vs ff, ff vs cpd, nmpc vs cpd (those present)"),
    Key("study", "figures", "table", "the report's figures (keys below)", default_doc="{}"),
    Key("study.controllers.<name>", "scenario", "string", "the scenario file, with {case}", default_doc="required"),
    Key("study.controllers.<name>", "label", "string", "the name in tables and figures",
        default_doc="C-PD, FF, NMPC for cpd, ff, nmpc; else the name"),
    Key("study.controllers.<name>", "parameters", "table", "instance -> { parameter = value } over the "
        "scenario's", default_doc="{}"),
    Key("study.controllers.<name>", "physics", "table", "a [physics] table merged over the study's",
        default_doc="{}"),
    Key("study.compare[]", "candidate", "string", "a controller of the study", default_doc="required"),
    Key("study.compare[]", "baseline", "string", "another controller of the study", default_doc="required"),
    Key("study.compare[]", "label", "string", "the comparison's name", default_doc="\"<candidate> vs <baseline>\""),
    Key("study.figures", "trajectory_case", "string", "the case of the trajectory figure (Fig. traj_spacial)",
        default_doc="the first case"),
    Key("study.figures", "time_history_case", "string", "the case of the time-history figure "
        "(Fig. traj_time_history)", default_doc="the second case"),
    Key("study.figures", "segment", "list of numbers", "[t0, t1], the time-history figure's segment",
        unit="s", default_doc="the first 100 s of the mission"),
)
STUDY = by_path(STUDY_KEYS)
