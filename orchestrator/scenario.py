"""Scenario files: parsing and structural validation (TOML, read with :mod:`tomllib`).

Format
------
::

    name = "cpd_W1"                 # optional, default: the file's stem
    description = "..."             # optional

    [experiment]
    start = 0.0                     # optional, default 0.0 (s)
    stop = 600.0                    # required (s)
    step = 0.1                      # optional, default 0.1 (s): the communication step h
    warmup = 300.0                  # optional, default = start: the mission starts here and
                                    # the metrics use [warmup, stop]
    algorithm = "gauss-seidel"      # optional: "gauss-seidel" (default) or "jacobi"

    [sea]                           # optional sections of scenario-level values, bound to
    state = "W1"                    # FMU parameters (table below)
    seed = 1
    frequency_spacing = "geometric" # optional: "uniform" (default), "geometric", "random"
    scale_to_Hs = true              # optional, default false: the sea's Hs = Table I's
    # or, instead of state: a sea from data (orchestrator/measured_sea.py)
    # spectrum = "buoy.csv"         # a measured spectrum: CSV, NDBC or CDIP file
    # spectrum_time = "2023-01-01 01:40"   # which spectrum of an NDBC / CDIP file (UTC)
    # record = "zeta.csv"           # a measured elevation record at the buoy (time, elevation)
    [noise]
    seed = 2
    [geometry]
    water_depth = 54.0
    buoy_distance = 50.0            # optional: the older name of mission.start_x (below)

    [mission]                       # optional: the square mission (orchestrator.mission);
    depth = 8.0                     # these are the defaults, the paper's: start and end at
    start_x = 50.0                  # (x, depth) = (50, 8) m, 50 m down-wave of the buoy,
    side = 5.0                      # a 5 m square flown in 4 x 75 s from experiment.warmup
    leg_duration = 75.0

    [physics]                       # optional: the wave-load physics of every model
    preset = "paper"                # "paper" (default), "consistent" or "full" (components.waves.physics)
    munk = "relative"               # per-term overrides of the preset: munk, drag
                                    # ("absolute" | "relative"), wave_inertia ("paper" | "full"),
                                    # strip_velocity ("centre" | "rigid"), fluid_acceleration
                                    # ("earth" | "body"), froude_krylov_moment ("none" | "buoyancy")
    predictor = { drag = "absolute" }   # optional: terms of the predicted load (DSWP) only,
                                    # a deliberate plant/model mismatch (below)

    [fmus.waves]                    # instance name -> FMU (scenario order matters: it breaks
    fmu = "WaveField"               # ties of the Gauss-Seidel order)
    parameters = { n_strips = 8 }   # FMI parameter name -> float, int, bool or string

    [[connections]]
    from = "vehicle.eta"            # "<instance>.<variable or prefix>", an output
    to = "waves.eta"                # "<instance>.<variable or prefix>", an input

    [output]
    record = ["vehicle.eta", "reference.x_ref", "controller.mu"]   # default: every output

    [metrics]                       # optional: the variables the metrics use, by role
    pose = "vehicle.eta"            # (these are the defaults)
    reference = "reference.x_ref"
    control = "controller.mu"
    solver = "controller.stats"     # optional: solver statistics outputs (NMPC), summarised

``fmu`` is a model identifier of this project (built on demand, see
:func:`components.fmi.build.discover`) or a path to a ``.fmu`` file (relative to the scenario
file's folder). Instance names are identifiers (letters, digits, ``_``; no dots).

Variables and prefixes: ``"<instance>.<name>"`` names the variable ``<name>`` if the FMU has
one, else every variable ``<name>.*`` and ``<name>[...]`` in model-description order (a port:
``vehicle.eta`` -> ``eta.x``, ``eta.depth``, ``eta.theta``). A connection pairs its two sides
element by element in that order; the sizes must match.

Every key not listed above is an error naming it, so that a typo cannot pass silently. Each key's
type, default, unit and meaning is declared once in :mod:`orchestrator.keys`, which the
checks of the plain-valued sections (sea, noise, geometry, mission) use and from which the
scenario reference is generated.

Bindings of scenario-level values to FMU parameters
---------------------------------------------------
Each value is applied to every FMU that declares a parameter of that name, unless the
instance's own ``parameters`` set it. Values of absent optional sections are not applied,
except the mission's: its defaults are the paper's mission, always applied, so that the
vehicle, the EKF and the Reference start from one pose (orchestrator.mission; an instance's
own start pose that contradicts another FMU's is refused, :func:`check_start_pose`).

======================================  =============================================
scenario value                          FMU parameter(s)
======================================  =============================================
``sea.state``                           ``sea_state``
``sea.seed``                            ``wave_seed``
``sea.frequency_spacing``               ``frequency_spacing`` (uniform, geometric, random)
``sea.scale_to_Hs``                     ``scale_to_Hs`` (true: Hs of Table I)
``sea.spectrum`` (+ ``spectrum_time``)  ``sea_state`` = "spectrum", ``spectrum`` (the bins read)
``sea.record``                          ``sea_state`` = "record", ``record_sea`` (the fitted sea)
``noise.seed``                          ``noise_seed``
``geometry.water_depth``                ``water_depth``
``mission.start_x`` (or                 ``buoy_distance``, ``start_x``, ``x0.x``
``geometry.buoy_distance``)
``mission.depth``                       ``start_depth``, ``x0.depth``
``mission.side``                        ``side``
``4 mission.leg_duration``              ``mission_duration``
``experiment.warmup``                   ``mission_start``
``experiment.step``                     ``dt``
``physics`` (preset and overrides)      ``munk``, ``drag``, ``wave_inertia``, ``strip_velocity``,
                                        ``fluid_acceleration``, ``froude_krylov_moment``
======================================  =============================================

The physics options are resolved from ``[physics]`` (absent: the "paper" preset) and applied
to every FMU that declares them (WaveField, DSWP), always, so that the true load and the
predicted load (hence the FF and the NMPC) use one physics. An instance's own
``parameters`` may repeat the resolved value but not contradict it: a contradiction is an
error naming both (a half-applied physics is then a deliberate edit of ``[physics]``, never
an accident of one FMU's parameters). The one deliberate mismatch is ``[physics.predictor]``
(terms only, e.g. ``predictor = { drag = "absolute" }``): the predicted load (the DSWP's
instances, hence the FF's and the NMPC's model) keeps those forms while the plant uses the
scenario's, the experiment "the plant changes, the controllers' model does not".

The experiment values are checked here (step > 0, stop > start, stop - start a whole number
of steps, warmup in [start, stop]); everything that needs the FMUs' model descriptions
(variables, units, parameter names and types) is checked in :mod:`orchestrator.system`.
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Dict, Mapping, Optional, Tuple

from components.waves import physics as _physics

from . import keys
from . import mission as mission_mod
from .mission import Mission

ALGORITHMS = ("gauss-seidel", "jacobi")
DEFAULT_STEP = 0.1
DEFAULT_ROLES = {"pose": "vehicle.eta", "reference": "reference.x_ref", "control": "controller.mu",
                 "solver": "controller.stats"}

# Relative tolerance within which (stop - start) / step counts as a whole number.
_WHOLE_TOL = 1e-9
# At most this many steps per run (a run's rows must also fit in memory and on disk,
# orchestrator.run.check_output).
MAX_STEPS = 10 ** 9
# An FMI 2.0 Integer is a 32-bit C int (fmi2Integer): a larger value set through FMPy wraps
# around silently. Seeds go through it, then to numpy's default_rng (which takes any
# non-negative integer): a seed must lie in [0, INT32_MAX].
INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1
_INSTANCE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# The wave-load physics terms (components.waves.physics), each bound to the FMU parameter of its name.
PHYSICS_TERMS = tuple(_physics.TERMS)

# The sections and their keys, from the declarations in orchestrator.keys (type, default, unit,
# meaning of each: docs/reference/scenario.md is generated from them).
_KEYS = keys.sections(keys.SCENARIO_KEYS)
_SECTIONS: Dict[str, Tuple[str, ...]] = {s: names for s, names in _KEYS.items()
                                         if s and "<" not in s and "[" not in s}
_TOP = _KEYS[""] + tuple(_SECTIONS)
# Sections whose keys are plain values, checked by their declarations alone.
_PLAIN = ("sea", "noise", "geometry", "mission")


class ScenarioError(ValueError):
    """A scenario that does not follow the format (the message names the key)."""


@dataclass(frozen=True)
class Experiment:
    """Fixed-step experiment: t_k = start + k step, k = 0 .. n_steps (docs/architecture.md, "Time")."""

    start: float
    stop: float
    step: float
    warmup: float
    algorithm: str

    @property
    def n_steps(self) -> int:
        return int(round((self.stop - self.start) / self.step))

    def time(self, k: int) -> float:
        """t_k from the integer k (never by accumulating h)."""
        return self.start + k * self.step


@dataclass(frozen=True)
class FmuSpec:
    """One FMU instance of the scenario."""

    instance: str
    fmu: str
    parameters: Dict[str, Any]


@dataclass(frozen=True)
class ConnectionSpec:
    """One ``[[connections]]`` entry (``number`` counts from 1 in file order)."""

    source: str
    target: str
    number: int

    def describe(self) -> str:
        return f"connection {self.number} ({self.source} -> {self.target})"


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    experiment: Experiment
    sea: Dict[str, Any]
    noise: Dict[str, Any]
    geometry: Dict[str, Any]
    fmus: Dict[str, FmuSpec]
    connections: Tuple[ConnectionSpec, ...]
    record: Optional[Tuple[str, ...]]          # None: every output
    roles: Dict[str, str]                      # metrics role -> "<instance>.<variable>"
    explicit_roles: Tuple[str, ...]            # roles given in the file (checked strictly)
    base_dir: Path
    source: Optional[Path]
    data: Dict[str, Any] = field(repr=False)   # the parsed TOML, for the summary
    mission: Mission = field(default_factory=lambda: mission_mod.resolve({}, {}))
    overrides: Dict[str, Any] = field(default_factory=dict)   # key -> value (orchestrator.overrides)
    measured: Optional[Any] = None             # measured_sea.MeasuredSea: [sea] spectrum / record

    def seeds(self) -> Dict[str, Any]:
        return {"sea.seed": self.sea.get("seed"), "noise.seed": self.noise.get("seed")}

    def with_algorithm(self, algorithm: str) -> "Scenario":
        """The same scenario with another master algorithm (the CLI's ``--algorithm``)."""
        if algorithm not in ALGORITHMS:
            raise ScenarioError(f"experiment.algorithm must be one of {list(ALGORITHMS)}, got {algorithm!r}")
        e = self.experiment
        data = dict(self.data)
        data["experiment"] = {**data.get("experiment", {}), "algorithm": algorithm}
        return replace(self, experiment=Experiment(e.start, e.stop, e.step, e.warmup, algorithm), data=data)


def physics_of(data: Mapping[str, Any], predictor: bool = False):
    """The :class:`components.waves.physics.Physics` of a parsed scenario's ``[physics]``
    table (absent: the "paper" preset); with ``predictor``, the physics of the predicted load
    (``[physics.predictor]`` applied over it). A bad value raises :class:`ScenarioError`."""
    from components.waves import physics
    table = dict(data.get("physics", {}))
    override = table.pop("predictor", {})
    if not isinstance(override, Mapping):
        raise ScenarioError(f"physics.predictor must be a table of physics terms, got {override!r}")
    unknown = set(override) - set(physics.TERMS)
    if unknown:
        raise ScenarioError(f"physics.predictor: unknown term(s) {sorted(unknown)}; valid: "
                            f"{list(physics.TERMS)} (the preset is the scenario's)")
    preset = table.pop("preset", "paper")
    for key, value in list(table.items()) + [(f"predictor.{k}", v) for k, v in override.items()]:
        if not isinstance(value, str):
            raise ScenarioError(f"physics.{key} must be a string, got {value!r}")
    try:
        resolved = physics.resolve(preset, **table)
        predicted = physics.resolve(preset, **{**table, **override})   # checked either way
    except ValueError as exc:
        raise ScenarioError(f"physics: {exc}") from None
    return predicted if predictor else resolved


# The FMU whose load is the predicted one (DSWP: its tau_pred feeds the FF and the NMPC);
# ``[physics.predictor]`` applies to its instances only.
PREDICTOR_FMU = "DSWP"
# The FMU of the square mission, whose duration must be a whole number of 4 dt.
REFERENCE_FMU = "Reference"


# ---------------------------------------------------------------------------- bindings
@dataclass(frozen=True)
class Binding:
    """A scenario-level value and the FMU parameter names it is bound to."""

    source: str
    targets: Tuple[str, ...]
    value: Callable[[Scenario], Any]   # None when the value is absent from the scenario


BINDINGS: Tuple[Binding, ...] = (
    Binding("sea.state", ("sea_state",), lambda s: s.sea.get("state")),
    Binding("sea.seed", ("wave_seed",), lambda s: s.sea.get("seed")),
    Binding("sea.frequency_spacing", ("frequency_spacing",), lambda s: s.sea.get("frequency_spacing")),
    Binding("sea.scale_to_Hs", ("scale_to_Hs",), lambda s: s.sea.get("scale_to_Hs")),
    Binding("noise.seed", ("noise_seed",), lambda s: s.noise.get("seed")),
    Binding("geometry.water_depth", ("water_depth",), lambda s: s.geometry.get("water_depth")),
    Binding("mission.start_x", ("buoy_distance", "start_x", "x0.x"), lambda s: s.mission.start_x),
    Binding("mission.depth", ("start_depth", "x0.depth"), lambda s: s.mission.depth),
    Binding("mission.side", ("side",), lambda s: s.mission.side),
    Binding("4 mission.leg_duration", ("mission_duration",), lambda s: s.mission.duration),
    Binding("experiment.warmup", ("mission_start",), lambda s: s.experiment.warmup),
    Binding("experiment.step", ("dt",), lambda s: s.experiment.step),
) + tuple(Binding(f"physics.{term}", (term,), lambda s, term=term: getattr(physics_of(s.data), term))
          for term in PHYSICS_TERMS)
# The same terms for the predictor's instances, with [physics.predictor] applied.
_PREDICTOR_BINDINGS: Tuple[Binding, ...] = tuple(
    Binding(f"physics.{term} (with physics.predictor)", (term,),
            lambda s, term=term: getattr(physics_of(s.data, predictor=True), term))
    for term in PHYSICS_TERMS)
# Bindings an instance's own parameters may not contradict (module docstring).
_STRICT = set(PHYSICS_TERMS)


def coerce_parameter(where: str, name: str, fmi_type: str, value: Any,
                     items: Optional[Mapping[str, int]] = None) -> Any:
    """``value`` as the Python value of an FMI parameter of type ``fmi_type``; raise naming
    ``where`` and ``name`` if it has the wrong type. An Enumeration takes an item's name (the
    scenario's text form, ``"W2"``) or its value, and so does an Integer choice (a parameter
    with ``items``); with its ``items`` (name -> value) known, the value is returned, else the
    name or value as given."""
    ok = False
    if fmi_type in ("Integer", "Enumeration") and items is not None or (
            fmi_type == "Enumeration" and isinstance(value, str)):
        if items is None:
            return value
        if isinstance(value, str) and value in items:
            return int(items[value])
        if isinstance(value, int) and not isinstance(value, bool) and value in items.values():
            return int(value)
        listed = ", ".join(f"{n!r} ({v})" for n, v in items.items())
        raise ScenarioError(f"{where}: parameter {name} takes one of {listed}, got {value!r}")
    if fmi_type == "Real":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        out = float(value) if ok else None
    elif fmi_type in ("Integer", "Enumeration"):
        ok = isinstance(value, int) and not isinstance(value, bool)
        out = int(value) if ok else None
        if ok and not INT32_MIN <= value <= INT32_MAX:
            raise ScenarioError(f"{where}: parameter {name} is an FMI Integer (32 bits), it must lie in "
                                f"[{INT32_MIN}, {INT32_MAX}], got {value!r}")
    elif fmi_type == "Boolean":
        ok = isinstance(value, bool)
        out = value
    elif fmi_type == "String":
        ok = isinstance(value, str)
        out = value
    if not ok:
        raise ScenarioError(f"{where}: parameter {name} is of type {fmi_type}, got the "
                            f"{type(value).__name__} {value!r}")
    return out


def resolve_parameters(scenario: Scenario, instance: str, declared: Mapping[str, str],
                       fmu_label: str = "", items: Optional[Mapping[str, Mapping[str, int]]] = None
                       ) -> Dict[str, Any]:
    """The parameter values to set on ``instance``: its own ``parameters`` and the bound
    scenario-level values (table in the module docstring), checked against ``declared``
    (FMI parameter name -> FMI type name) and converted to the declared types; a choice's
    item names to their values where ``items`` (parameter -> item name -> value) gives them."""
    items = items or {}
    spec = scenario.fmus[instance]
    where = f"fmus.{instance}.parameters"
    label = fmu_label or spec.fmu
    values: Dict[str, Any] = {}
    for name, value in spec.parameters.items():
        if name not in declared:
            raise ScenarioError(f"{where}: FMU {label} has no parameter {name!r}; its parameters: "
                                f"{sorted(declared)}")
        values[name] = coerce_parameter(where, name, declared[name], value, items.get(name))
    bindings = BINDINGS
    if label == PREDICTOR_FMU:
        bindings = tuple(b for b in BINDINGS if not b.source.startswith("physics.")) + _PREDICTOR_BINDINGS
    if scenario.measured is not None:
        # The sea read from a file (orchestrator.measured_sea) goes to the FMUs that declare its
        # parameters (the WaveField), never overridden by an instance's own.
        for name, value in scenario.measured.parameters.items():
            if name not in declared:
                continue
            if name in spec.parameters:
                raise ScenarioError(f"{where}.{name} = {spec.parameters[name]!r} contradicts "
                                    f"{scenario.measured.key} (the scenario's sea is read from a file): "
                                    f"remove it from the instance's parameters")
            values[name] = coerce_parameter(f"{scenario.measured.key} bound to instance {instance}",
                                            name, declared[name], value, items.get(name))
    for binding in bindings:
        value = binding.value(scenario)
        if value is None:
            continue
        for target in binding.targets:
            if target in declared and target not in values:
                values[target] = coerce_parameter(
                    f"{binding.source} bound to instance {instance}", target, declared[target], value,
                    items.get(target))
            elif (target in _STRICT and target in values
                  and values[target] != coerce_parameter("", target, declared[target], value, items.get(target))):
                raise ScenarioError(
                    f"{where}.{target} = {values[target]!r} contradicts {binding.source} = {value!r} "
                    f"(from [physics]): set it in [physics] so that every model uses it")
    if label == REFERENCE_FMU and "mission_duration" in values and "dt" in values:
        # The square's corners on the sample grid, and some of the mission in the run: refused
        # here, before any FMU is loaded (a study checks every run's scenario before the first
        # one starts).
        from components.reference.square import leg_steps
        try:
            leg_steps(values["mission_duration"], values["dt"])
        except ValueError as exc:
            if "mission_duration" in spec.parameters:
                raise ScenarioError(f"{where}: {exc} (the square's corners on the sample grid)") from None
            raise ScenarioError(f"mission.leg_duration = {scenario.mission.leg_duration!r} s is not a whole number "
                                f"of steps of {values['dt']!r} s (fmus.{instance}'s dt): the square's corners must "
                                f"be on the sample grid") from None
        start = values.get("mission_start", scenario.experiment.warmup)
        if start >= scenario.experiment.stop:
            raise ScenarioError(f"fmus.{instance}: the mission starts at t = {start!r} s (experiment.warmup unless "
                                f"set on the instance), at or after experiment.stop = {scenario.experiment.stop!r} "
                                f"s: none of it is in the run")
    return values


def check_start_pose(scenario: Scenario, parameters: Mapping[str, Mapping[str, Any]],
                     starts: Mapping[str, Mapping[str, Any]]) -> None:
    """Refuse a start pose (the vehicle's initial state, the EKF's initial estimate, the
    Reference's start point) on which the FMUs disagree, naming both values and where each
    comes from (orchestrator.mission). ``parameters``: instance -> the values
    :func:`resolve_parameters` gave it; ``starts``: instance -> its parameters' declared
    start values."""
    bound_by = {t: b.source for b in BINDINGS for t in b.targets}
    entries = []
    for inst, values in parameters.items():
        own = scenario.fmus[inst].parameters
        for name in (n for names in mission_mod.POSE_PARAMETERS.values() for n in names):
            if name in own:
                entries.append((inst, name, float(values[name]), f"fmus.{inst}.parameters.{name}"))
            elif name in values:
                entries.append((inst, name, float(values[name]), f"{bound_by.get(name, '?')} (bound to fmus.{inst}'s "
                                                                 f"{name})"))
            elif starts.get(inst, {}).get(name) is not None:
                entries.append((inst, name, float(starts[inst][name]), f"fmus.{inst}'s {name} (its default)"))
    try:
        mission_mod.check_start_pose(entries)
    except mission_mod.MissionError as exc:
        raise ScenarioError(str(exc)) from None


# ---------------------------------------------------------------------------- parsing
def read_toml(path, what: str = "scenario", error=None) -> Dict[str, Any]:
    """The TOML table of a scenario or study file; a missing file or bad TOML raises ``error``
    (default :class:`ScenarioError`) naming the file."""
    error = error or ScenarioError
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} file {str(path)!r} does not exist")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (TOML files are UTF-8): byte {exc.start} is "
                    f"{exc.object[exc.start:exc.start + 1]!r}") from None
    except OSError as exc:
        raise error(f"{what} file {str(path)!r} cannot be read: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


def name_and_description(data: Dict[str, Any], default_name: str, error=None) -> Tuple[str, str]:
    """The ``name`` (usable as a results folder name) and ``description`` of a scenario or
    study file."""
    error = error or ScenarioError
    name = data.get("name", default_name)
    if (not isinstance(name, str) or not name or "/" in name or "\\" in name or name in (".", "..")
            or any(ord(c) < 32 or ord(c) == 127 for c in name)):
        raise error(f"name must be a non-empty string usable as a folder name (no '/', '\\' or control "
                    f"character such as NUL), got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise error(f"description must be a string, got {description!r}")
    return name, description


def load(path) -> Scenario:
    """Read and check a scenario file."""
    path = Path(path)
    data = read_toml(path)
    return parse(data, default_name=path.stem, base_dir=path.resolve().parent, source=path.resolve())


def loads(text: str, default_name: str = "scenario", base_dir=None) -> Scenario:
    """Parse and check a scenario given as TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario is not valid TOML: {exc}") from None
    return parse(data, default_name=default_name, base_dir=base_dir)


def parse(data: Mapping[str, Any], default_name: str = "scenario", base_dir=None,
          source: Optional[Path] = None) -> Scenario:
    """Check the parsed TOML ``data`` against the format and build a :class:`Scenario`."""
    _only(data, _TOP, "")
    for section, names in _SECTIONS.items():
        if section in data:
            _table(data[section], section)
            _only(data[section], names, section)

    name, description = name_and_description(data, default_name)
    physics_of(data)   # checked here, applied by resolve_parameters

    experiment = _experiment(data.get("experiment"))
    for section in _PLAIN:
        for key, value in data.get(section, {}).items():   # (not `name`: the scenario's)
            _checked(f"{section}.{key}", value)
    sea = dict(data.get("sea", {}))
    noise = dict(data.get("noise", {}))
    geometry = dict(data.get("geometry", {}))
    try:
        mission = mission_mod.resolve(data.get("mission", {}), geometry)
    except mission_mod.MissionError as exc:
        raise ScenarioError(str(exc)) from None

    fmus = _fmus(data.get("fmus"))
    connections = _connections(data.get("connections", []), fmus)
    from . import measured_sea
    measured = measured_sea.load(data, Path(base_dir) if base_dir else Path.cwd(), experiment.start,
                                 experiment.stop, experiment.step, ScenarioError)

    record = None
    if "record" in data.get("output", {}):
        items = data["output"]["record"]
        if not isinstance(items, list) or not all(isinstance(r, str) for r in items):
            raise ScenarioError(f"output.record must be a list of strings, got {items!r}")
        for i, item in enumerate(items):
            _reference(f"output.record[{i}]", item, fmus)
        record = tuple(items)

    roles = dict(DEFAULT_ROLES)
    explicit = []
    for role, ref in data.get("metrics", {}).items():
        if not isinstance(ref, str):
            raise ScenarioError(f"metrics.{role} must be a string, got {ref!r}")
        _reference(f"metrics.{role}", ref, fmus)
        roles[role] = ref
        explicit.append(role)

    return Scenario(name, description, experiment, sea, noise, geometry, fmus, connections, record,
                    roles, tuple(explicit), Path(base_dir) if base_dir else Path.cwd(), source,
                    _plain(data), mission, measured=measured)


def split_reference(ref: str) -> Tuple[str, str]:
    """``"<instance>.<variable>"`` -> (instance, variable)."""
    instance, _, variable = ref.partition(".")
    return instance, variable


def _experiment(table) -> Experiment:
    if table is None:
        raise ScenarioError("missing section [experiment] (it needs at least stop)")
    if "stop" not in table:
        raise ScenarioError("experiment.stop is missing")
    start = _number("experiment.start", table.get("start", 0.0))
    stop = _number("experiment.stop", table["stop"])
    step = _number("experiment.step", table.get("step", DEFAULT_STEP))
    warmup = _number("experiment.warmup", table.get("warmup", start))
    algorithm = table.get("algorithm", "gauss-seidel")
    if step <= 0.0:
        raise ScenarioError(f"experiment.step must be > 0, got {step!r}")
    if stop <= start:
        raise ScenarioError(f"experiment.stop must be > experiment.start = {start!r}, got {stop!r}")
    steps = (stop - start) / step
    if not math.isfinite(steps) or steps > MAX_STEPS:
        raise ScenarioError(f"experiment: (stop - start) / step = {steps!r} steps; at most {MAX_STEPS} "
                            f"are allowed")
    if abs(steps - round(steps)) > _WHOLE_TOL * max(1.0, steps):
        raise ScenarioError(f"experiment: stop - start = {stop - start!r} is not a whole number of "
                            f"steps of {step!r} ({steps!r} steps)")
    if not start <= warmup <= stop:
        raise ScenarioError(f"experiment.warmup must lie in [start, stop] = [{start!r}, {stop!r}], "
                            f"got {warmup!r}")
    if algorithm not in ALGORITHMS:
        raise ScenarioError(f"experiment.algorithm must be one of {list(ALGORITHMS)}, got {algorithm!r}")
    return Experiment(start, stop, step, warmup, algorithm)


def _fmus(table) -> Dict[str, FmuSpec]:
    if not table:
        raise ScenarioError("missing section [fmus] (at least one [fmus.<instance>])")
    _table(table, "fmus")
    out: Dict[str, FmuSpec] = {}
    for instance, spec in table.items():
        key = f"fmus.{instance}"
        if not _INSTANCE.match(instance):
            raise ScenarioError(f"{key}: instance names are identifiers (letters, digits, _), got {instance!r}")
        _table(spec, key)
        _only(spec, ("fmu", "parameters"), key)
        if "fmu" not in spec:
            raise ScenarioError(f"{key}.fmu is missing")
        if not isinstance(spec["fmu"], str) or not spec["fmu"]:
            raise ScenarioError(f"{key}.fmu must be a model identifier or a path, got {spec['fmu']!r}")
        params = spec.get("parameters", {})
        _table(params, f"{key}.parameters")
        for pname, value in params.items():
            if not isinstance(value, (bool, int, float, str)):
                raise ScenarioError(f"{key}.parameters.{pname} must be a float, int, bool or string, "
                                    f"got {value!r}")
            if isinstance(value, float) and not math.isfinite(value):
                raise ScenarioError(f"{key}.parameters.{pname} must be finite, got {value!r}")
        out[instance] = FmuSpec(instance, spec["fmu"], dict(params))
    return out


def _connections(items, fmus) -> Tuple[ConnectionSpec, ...]:
    if not isinstance(items, list):
        raise ScenarioError(f"connections must be an array of tables ([[connections]]), got {items!r}")
    out = []
    for i, item in enumerate(items, start=1):
        key = f"connections[{i}]"
        _table(item, key)
        _only(item, ("from", "to"), key)
        for side in ("from", "to"):
            if side not in item:
                raise ScenarioError(f"{key}.{side} is missing")
            if not isinstance(item[side], str):
                raise ScenarioError(f"{key}.{side} must be a string, got {item[side]!r}")
        spec = ConnectionSpec(item["from"], item["to"], i)
        _reference(f"{spec.describe()} 'from'", spec.source, fmus)
        _reference(f"{spec.describe()} 'to'", spec.target, fmus)
        out.append(spec)
    return tuple(out)


def _reference(where: str, ref: str, fmus) -> None:
    instance, variable = split_reference(ref)
    if not variable:
        raise ScenarioError(f"{where}: {ref!r} is not of the form '<instance>.<variable>'")
    if instance not in fmus:
        raise ScenarioError(f"{where}: unknown instance {instance!r} in {ref!r}; instances: {list(fmus)}")


def _only(table: Mapping[str, Any], allowed, where: str) -> None:
    for key in table:
        if key not in allowed:
            full = f"{where}.{key}" if where else key
            raise ScenarioError(f"unknown scenario key {full!r} (allowed{' in ' + where if where else ''}: "
                                f"{list(allowed)})")


def _table(value, where: str) -> None:
    if not isinstance(value, dict):
        raise ScenarioError(f"{where} must be a table, got {value!r}")


def _checked(path: str, value) -> Any:
    """``value`` checked by the declaration of the key ``path`` (orchestrator.keys)."""
    try:
        return keys.SCENARIO[path].check(value)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None


def _number(key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ScenarioError(f"{key} must be finite, got {value!r}")
    return float(value)


def _plain(value):
    """The TOML data as JSON-serialisable plain data (TOML dates become strings)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)
