"""From a scenario to a checked system: FMU files, model descriptions, parameter values,
scalar connections, and the Gauss-Seidel order.

Everything that can be wrong with a scenario is found here, before any FMU is instantiated,
and raised as a :class:`SystemError_` (a ``ValueError``) naming the culprit:

* an unknown FMU (model identifier or path);
* an unknown instance or variable in a connection, the record list or the metrics roles;
* a connection in the wrong direction (``from`` must be an output, ``to`` an input), between
  variables of different types or of different declared units (a missing unit on one side is
  accepted), or between prefix blocks of different sizes;
* an input connected twice; an unconnected input without a start value (an unconnected
  input with one keeps it for the whole run: the summary's notes list every such input);
* a horizon input fed by a predictor of a shorter horizon: an instance with an Integer
  parameter ``N`` whose horizon rows (``port[j]...``) come from an instance with a smaller
  ``N`` (the NMPC's tau_pred from the DSWP) would see zero rows beyond the source's N while
  the preview is flagged valid;
* an FMU file that is not a zip archive or has an entry name that is absolute, has a
  drive letter, a backslash or a ``..`` component (it would extract outside its folder);
* an unknown parameter name or a parameter value of the wrong type;
* a start pose on which the FMUs disagree (the vehicle's ``x0``, the EKF's ``x0``, the
  Reference's start point: :func:`orchestrator.scenario.check_start_pose`);
* an algebraic loop: a cycle in the variable graph made of the connections (output -> input)
  and the ModelStructure dependencies (input -> output of the same FMU); an FMU whose
  outputs are state outputs (``dependencies=""``) breaks the cycle. The message lists the
  variables on the cycle.

Real, Integer and Boolean variables are exchanged and recorded (a flag such as the DSWP's
``preview_valid`` is a Boolean, a solver's status an Integer; the recorder writes true as 1);
a connection joins two variables of one of these types, the same on both ends; Strings and
Enumerations are not connected.

Gauss-Seidel order (:func:`gauss_seidel_schedule`): FMU A precedes FMU B when a connection
from A feeds an input of B that one of B's outputs depends on (direct feedthrough); the
order is a topological sort of that graph, ties broken by scenario order. Inputs without
feedthrough (the EKF's mu) do not constrain it; the master sets them once every output has
been read, before stepping (:mod:`orchestrator.master`).
"""
from __future__ import annotations

import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from fmpy import read_model_description

from .scenario import Scenario, ScenarioError, check_start_pose, resolve_parameters, split_reference


# The FMI types the master exchanges and records (fmi2Get/SetReal, Integer, Boolean).
EXCHANGED = ("Real", "Integer", "Boolean")


def start_number(v: "Variable") -> float:
    """A variable's start value as the float the master records (a Boolean's true: 1.0)."""
    if v.type == "Boolean":
        return 1.0 if str(v.start).strip().lower() in ("true", "1") else 0.0
    return float(v.start)


class SystemError_(ScenarioError):
    """A scenario that cannot be co-simulated as written (the message names the culprit)."""


@dataclass(frozen=True)
class Variable:
    """One scalar variable of one FMU instance (from its model description)."""

    instance: str
    name: str
    vr: int
    causality: str
    variability: str
    type: str
    unit: Optional[str]
    start: Optional[str]
    description: str
    # Outputs: the input names this output depends on (None: not declared, i.e. all inputs).
    depends_on: Optional[Tuple[str, ...]] = None
    maximum: Optional[float] = None      # the model description's max (a Real or an Integer)

    @property
    def full(self) -> str:
        return f"{self.instance}.{self.name}"


@dataclass
class Instance:
    """One FMU instance: its file, model description, variables and parameter values."""

    name: str
    fmu: str                         # as written in the scenario
    path: Path
    model_description: Any
    variables: Dict[str, Variable]   # model-description order
    parameters: Dict[str, Any]       # values to set at initialisation, converted to their types
    items: Dict[str, Dict[str, int]] = field(default_factory=dict)   # choices: item -> value

    def readable_parameters(self) -> Dict[str, Any]:
        """The parameter values, a choice's as its item's name (as a scenario gives it)."""
        names = {p: {v: n for n, v in items.items()} for p, items in self.items.items()}
        return {k: names[k].get(v, v) if k in names else v for k, v in self.parameters.items()}

    @property
    def model_identifier(self) -> str:
        return self.model_description.coSimulation.modelIdentifier

    @property
    def label(self) -> str:
        return f"{self.name} (FMU {self.model_identifier})"

    def inputs(self) -> List[Variable]:
        return [v for v in self.variables.values() if v.causality == "input"]

    def outputs(self) -> List[Variable]:
        return [v for v in self.variables.values() if v.causality == "output"]

    def expand(self, ref: str) -> List[Variable]:
        """The variables ``ref`` names: one variable, or the block ``ref.*`` / ``ref[...]``."""
        if ref in self.variables:
            return [self.variables[ref]]
        return [v for n, v in self.variables.items() if n.startswith(ref + ".") or n.startswith(ref + "[")]


@dataclass(frozen=True)
class Link:
    """One scalar connection, output -> input."""

    source: Variable
    target: Variable
    connection: str                  # the scenario connection it comes from


@dataclass
class System:
    scenario: Scenario
    instances: Dict[str, Instance]          # scenario order
    links: Tuple[Link, ...]
    record: Tuple[Variable, ...]
    roles: Dict[str, Tuple[Variable, ...]]  # metrics role -> variables (available roles only)
    notes: List[str] = field(default_factory=list)

    def reads(self) -> Dict[str, List[Variable]]:
        """Per instance, the outputs anybody reads (connections, record, metrics), in
        model-description order."""
        wanted = {l.source.full for l in self.links}
        wanted |= {v.full for v in self.record if v.causality == "output"}
        wanted |= {v.full for vs in self.roles.values() for v in vs if v.causality == "output"}
        return {name: [v for v in inst.outputs() if v.full in wanted]
                for name, inst in self.instances.items()}

    def schedule(self, algorithm: str) -> "Schedule":
        """The exchanges of one step for ``algorithm`` ("gauss-seidel" or "jacobi")."""
        if algorithm == "gauss-seidel":
            return gauss_seidel_schedule(self.instances, self.links, self.reads())
        if algorithm == "jacobi":
            return jacobi_schedule(self.instances, self.links, self.reads())
        raise ValueError(f"algorithm must be 'gauss-seidel' or 'jacobi', got {algorithm!r}")

    @property
    def order(self) -> Tuple[str, ...]:
        """The Gauss-Seidel order of the FMUs."""
        return self.schedule("gauss-seidel").order

    def source_of(self) -> Dict[str, Variable]:
        """Input (full name) -> the output connected to it."""
        return {l.target.full: l.source for l in self.links}


# ---------------------------------------------------------------------------- building
def _is_path(spec: str) -> bool:
    return spec.endswith(".fmu") or "/" in spec or "\\" in spec


def resolve_fmus(specs: Dict[str, str], base_dir: Path, fmu_dir: Optional[Path] = None,
                 log: Optional[Callable[[str], None]] = print) -> Dict[str, Path]:
    """The .fmu file of each ``where -> fmu`` entry: a path (relative to ``base_dir``, the
    scenario's folder) or a model identifier of this project, built if missing or stale.
    ``where`` names the entry in error messages (e.g. ``fmus.waves``)."""
    out: Dict[str, Path] = {}
    names: Dict[str, str] = {}
    for where, spec in specs.items():
        if _is_path(spec):
            path = Path(spec).expanduser()
            if not path.is_absolute():
                path = Path(base_dir) / path
            if path.is_dir():
                raise SystemError_(f"{where}: {spec!r} is a folder ({path}), not an FMU file: give the "
                                   f"path of a .fmu file or a model identifier")
            if not path.is_file():
                raise SystemError_(f"{where}: unknown FMU {spec!r}: no such file {path}")
            out[where] = path.resolve()
        else:
            names[where] = spec
    if names:
        from components.fmi import build

        known = build.discover()
        for where, spec in names.items():
            if spec not in known:
                raise SystemError_(f"{where}: unknown FMU {spec!r}; known FMUs: {sorted(known)} "
                                   f"(or give a path to a .fmu file)")
        built = build.ensure_built(sorted(set(names.values())), fmu_dir, log=log)
        out.update({where: built[spec] for where, spec in names.items()})
    return out


def resolve_fmu(spec: str, where: str, base_dir: Path, fmu_dir: Optional[Path] = None,
                log: Optional[Callable[[str], None]] = print) -> Path:
    """One entry of :func:`resolve_fmus`."""
    return resolve_fmus({where: spec}, base_dir, fmu_dir, log)[where]


def read_instance(name: str, spec: str, path: Path) -> Instance:
    """Model description of an FMU file as an :class:`Instance` (parameters not yet set).

    The description is read without FMPy's schema validation (``fmpy validate`` is the full
    check): the master checks what it relies on itself, and accepts, e.g., an input without a
    start value as long as it is connected."""
    _check_archive(name, path)
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:
        raise SystemError_(f"fmus.{name}: cannot read the model description of {path}: {exc}") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise SystemError_(f"fmus.{name}: {path} is not an FMI 2.0 co-simulation FMU "
                           f"(fmiVersion {md.fmiVersion!r})")
    deps: Dict[str, Optional[Tuple[str, ...]]] = {}
    for unknown in md.outputs:
        deps[unknown.variable.name] = (None if unknown.dependencies is None
                                       else tuple(d.name for d in unknown.dependencies))
    variables: Dict[str, Variable] = {}
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        variables[v.name] = Variable(name, v.name, int(v.valueReference), v.causality, v.variability,
                                     v.type, unit or None, v.start, v.description or "",
                                     deps.get(v.name) if v.causality == "output" else None,
                                     _number(getattr(v, "max", None)))
    return Instance(name, spec, Path(path), md, variables, {})


def choice_items(path) -> Dict[str, Dict[str, int]]:
    """Variable -> item name -> value of the choices an FMU file declares (the project's
    Integer choices and FMI Enumerations; :func:`components.fmi.adapter.choice_items`)."""
    import xml.etree.ElementTree as ET

    from components.fmi.adapter import choice_items as items_of
    try:
        with zipfile.ZipFile(path) as z:
            return items_of(ET.fromstring(z.read("modelDescription.xml")))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):   # the checks say what is wrong
        return {}


def _number(text) -> Optional[float]:
    try:
        return None if text is None else float(text)
    except (TypeError, ValueError):
        return None


def _check_bounds(inst: Instance) -> None:
    """Every parameter value within the maximum its FMU declares (this project's FMUs
    declare the bounds of components/limits.py): refused before any FMU is loaded."""
    for pname, value in inst.parameters.items():
        v = inst.variables.get(pname)
        if (v is not None and v.maximum is not None and isinstance(value, (int, float))
                and not isinstance(value, bool) and value > v.maximum):
            bound = int(v.maximum) if v.type == "Integer" else v.maximum
            raise SystemError_(f"fmus.{inst.name}: parameter {pname} = {value!r} exceeds the maximum {bound!r} "
                               f"that {inst.label} declares")


def _check_archive(name: str, path: Path) -> None:
    """The FMU file is a zip archive whose entries all extract inside its folder, within the
    limits of :mod:`orchestrator.archives` (a zip bomb is refused before anything is read)."""
    from .archives import ArchiveError, check

    try:
        names = [i.filename for i in check(path, f"fmus.{name}: {path}", "FMU")]
    except ArchiveError as exc:
        raise SystemError_(str(exc)) from None
    if "modelDescription.xml" not in names:
        raise SystemError_(f"fmus.{name}: {path} is a malformed FMU archive: no modelDescription.xml")


def build_system(scenario: Scenario, fmu_dir: Optional[Path] = None,
                 log: Optional[Callable[[str], None]] = print) -> System:
    """Resolve and check everything the scenario refers to (module docstring)."""
    instances: Dict[str, Instance] = {}
    paths = resolve_fmus({f"fmus.{n}": spec.fmu for n, spec in scenario.fmus.items()},
                         scenario.base_dir, fmu_dir, log)
    for name, spec in scenario.fmus.items():
        inst = read_instance(name, spec.fmu, paths[f"fmus.{name}"])
        declared = {v.name: v.type for v in inst.variables.values() if v.causality == "parameter"}
        inst.items = choice_items(inst.path)
        inst.parameters = resolve_parameters(scenario, name, declared, inst.model_identifier, inst.items)
        _check_bounds(inst)
        instances[name] = inst
    check_start_pose(scenario, {n: i.parameters for n, i in instances.items()},
                     {n: {v.name: v.start for v in i.variables.values() if v.causality == "parameter"}
                      for n, i in instances.items()})

    links = _links(scenario, instances)
    _check_inputs(instances, links)
    _check_horizons(instances, links)
    _check_algebraic_loops(instances, links)
    record = _record(scenario, instances)
    roles, notes = _roles(scenario, instances)
    notes = _unconnected(instances, links) + notes
    return System(scenario, instances, tuple(links), record, roles, notes)


def _port(name: str) -> str:
    """The port a variable belongs to: ``tau_pred[3].X`` -> ``tau_pred``, ``eta.x`` -> ``eta``."""
    return re.split(r"[.\[]", name, maxsplit=1)[0]


def _unconnected(instances: Dict[str, Instance], links: Sequence[Link]) -> List[str]:
    """A note per input port left (partly) unconnected: it keeps its start values."""
    connected = {l.target.full for l in links}
    notes = []
    for inst in instances.values():
        ports: Dict[str, List[Variable]] = {}
        for v in inst.inputs():
            if v.full not in connected:
                ports.setdefault(_port(v.name), []).append(v)
        for port, vs in ports.items():
            starts = sorted({str(v.start) for v in vs})
            shown = ", ".join(starts[:4]) + (", ..." if len(starts) > 4 else "")
            what = vs[0].full if len(vs) == 1 else f"{inst.name}.{port} ({len(vs)} variables)"
            notes.append(f"unconnected input: {what} of {inst.label} keeps its start value"
                         f"{'s' if len(vs) > 1 else ''} ({shown}) for the whole run")
    return notes


def _horizon(inst: Instance) -> Optional[int]:
    """An instance's horizon: its Integer parameter N (set or the declared start), or None."""
    v = inst.variables.get("N")
    if v is None or v.causality != "parameter" or v.type != "Integer":
        return None
    value = inst.parameters.get("N", v.start)
    try:
        return int(value)
    except (TypeError, ValueError):
        return None


def _check_horizons(instances: Dict[str, Instance], links: Sequence[Link]) -> None:
    for l in links:
        if "[" not in l.source.name or "[" not in l.target.name:
            continue
        src, dst = instances[l.source.instance], instances[l.target.instance]
        n_src, n_dst = _horizon(src), _horizon(dst)
        if n_src is not None and n_dst is not None and n_dst > n_src:
            raise SystemError_(
                f"{l.connection}: {dst.label} has the horizon N = {n_dst} but {src.label}, which feeds "
                f"its {_port(l.target.name)}, predicts only N = {n_src} steps: rows {n_src + 1}..{n_dst} "
                f"would be zero while the preview is flagged valid; set fmus.{src.name}.parameters.N "
                f"to at least {n_dst} (or the horizons equal)")


def _expand(instances: Dict[str, Instance], ref: str, where: str) -> List[Variable]:
    instance, variable = split_reference(ref)
    inst = instances[instance]
    found = inst.expand(variable)
    if not found:
        raise SystemError_(f"{where}: instance {inst.label} has no variable or prefix {variable!r}")
    return found


def _links(scenario: Scenario, instances: Dict[str, Instance]) -> List[Link]:
    links: List[Link] = []
    for c in scenario.connections:
        where = c.describe()
        src = _expand(instances, c.source, where)
        dst = _expand(instances, c.target, where)
        if len(src) != len(dst):
            raise SystemError_(f"{where}: size mismatch, {c.source} has {len(src)} variables "
                               f"({[v.name for v in src]}) and {c.target} has {len(dst)} "
                               f"({[v.name for v in dst]})")
        for s, d in zip(src, dst):
            if s.causality != "output":
                raise SystemError_(f"{where}: 'from' must be an output, {s.full} is {s.causality}")
            if d.causality != "input":
                raise SystemError_(f"{where}: 'to' must be an input, {d.full} is {d.causality}")
            if s.type != d.type:
                raise SystemError_(f"{where}: type mismatch, {s.full} is {s.type} and {d.full} is {d.type} "
                                   f"(a connection joins variables of one type)")
            if s.type not in EXCHANGED:
                raise SystemError_(f"{where}: only {', '.join(EXCHANGED)} variables can be connected, "
                                   f"{s.full} is {s.type}")
            if s.unit and d.unit and s.unit != d.unit:
                raise SystemError_(f"{where}: unit mismatch, {s.full} is in {s.unit!r} and {d.full} "
                                   f"in {d.unit!r}")
            links.append(Link(s, d, where))
    return links


def _check_inputs(instances: Dict[str, Instance], links: Sequence[Link]) -> None:
    seen: Dict[str, Link] = {}
    for l in links:
        if l.target.full in seen:
            first = seen[l.target.full]
            raise SystemError_(f"input {l.target.full} is connected twice: from {first.source.full} "
                               f"({first.connection}) and from {l.source.full} ({l.connection})")
        seen[l.target.full] = l
    for inst in instances.values():
        for v in inst.inputs():
            if v.full not in seen and v.start is None:
                raise SystemError_(f"input {v.full} of {inst.label} is not connected and has no start value")


def _feedthrough(inst: Instance) -> Dict[str, List[str]]:
    """Input name -> the outputs of the same FMU that depend on it."""
    inputs = [v.name for v in inst.inputs()]
    out: Dict[str, List[str]] = {n: [] for n in inputs}
    for o in inst.outputs():
        for i in (inputs if o.depends_on is None else o.depends_on):
            if i in out:
                out[i].append(o.name)
    return out


def _check_algebraic_loops(instances: Dict[str, Instance], links: Sequence[Link]) -> None:
    graph: Dict[str, List[str]] = {}
    for l in links:
        graph.setdefault(l.source.full, []).append(l.target.full)
    for inst in instances.values():
        for i, outs in _feedthrough(inst).items():
            graph.setdefault(f"{inst.name}.{i}", []).extend(f"{inst.name}.{o}" for o in outs)
    cycle = _find_cycle(graph)
    if cycle:
        raise SystemError_("algebraic loop (a cycle of direct feedthrough with no state-holding FMU "
                           "to break it): " + " -> ".join(cycle + [cycle[0]]))


def _find_cycle(graph: Dict[str, List[str]]) -> Optional[List[str]]:
    """One cycle of a directed graph as a list of nodes, or None (iterative DFS)."""
    WHITE, GREY, BLACK = 0, 1, 2
    colour: Dict[str, int] = {}
    for root in graph:
        if colour.get(root, WHITE) != WHITE:
            continue
        stack = [(root, iter(graph.get(root, ())))]
        path = [root]
        colour[root] = GREY
        while stack:
            node, children = stack[-1]
            for child in children:
                c = colour.get(child, WHITE)
                if c == GREY:
                    return path[path.index(child):]
                if c == WHITE:
                    colour[child] = GREY
                    stack.append((child, iter(graph.get(child, ()))))
                    path.append(child)
                    break
            else:
                colour[node] = BLACK
                stack.pop()
                path.pop()
    return None


@dataclass(frozen=True)
class Visit:
    """One exchange with one FMU in phase 1 of a step: set ``inputs``, then read ``outputs``."""

    instance: str
    inputs: Tuple[Variable, ...]
    outputs: Tuple[Variable, ...]


@dataclass(frozen=True)
class Schedule:
    """The exchanges of one communication step: the phase-1 visits in order, then the
    ``late`` inputs of each FMU (set once every output has been read), then the steps."""

    visits: Tuple[Visit, ...]
    late: Dict[str, Tuple[Variable, ...]]
    order: Tuple[str, ...]           # FMUs in order of first visit, then the unvisited ones


def gauss_seidel_schedule(instances: Dict[str, Instance], links: Sequence[Link],
                          reads: Dict[str, List[Variable]]) -> Schedule:
    """The Gauss-Seidel exchanges (module docstring). The next FMU visited is the first, in
    scenario order, whose pending outputs can all be computed (the sources of the inputs they
    depend on have been read): its connected inputs with read sources are set and those
    outputs read. When the FMU graph is acyclic this is its topological sort with ties broken
    by scenario order and each FMU is visited once. When FMUs feed each other without an
    algebraic loop (a state output of B feeds A, a feedthrough output of A feeds B), no FMU
    is complete; the first one with some computable outputs is visited for those, and
    visited again later for the rest."""
    names = list(instances)
    source = {l.target.full: l.source.full for l in links}
    inputs = {n: [v.name for v in inst.inputs()] for n, inst in instances.items()}
    pending = {n: list(reads[n]) for n in names}
    done: set = set()
    already_set: set = set()
    visits: List[Visit] = []

    def ready(o: Variable) -> bool:
        deps = inputs[o.instance] if o.depends_on is None else o.depends_on
        return all(source[f"{o.instance}.{i}"] in done for i in deps if f"{o.instance}.{i}" in source)

    while any(pending.values()):
        choice = next(((n, pending[n]) for n in names if pending[n] and all(map(ready, pending[n]))), None)
        if choice is None:
            choice = next(((n, [o for o in pending[n] if ready(o)]) for n in names
                           if any(map(ready, pending[n]))), None)
        if choice is None:  # excluded by the algebraic-loop check
            raise SystemError_(f"no Gauss-Seidel schedule for the outputs {pending}")
        name, outs = choice
        ins = tuple(v for v in instances[name].inputs()
                    if v.full in source and v.full not in already_set and source[v.full] in done)
        visits.append(Visit(name, ins, tuple(outs)))
        already_set.update(v.full for v in ins)
        done.update(o.full for o in outs)
        pending[name] = [o for o in pending[name] if o not in outs]
    late = {n: tuple(v for v in inst.inputs() if v.full in source and v.full not in already_set)
            for n, inst in instances.items()}
    order = list(dict.fromkeys(v.instance for v in visits))
    order += [n for n in names if n not in order]
    return Schedule(tuple(visits), late, tuple(order))


def jacobi_schedule(instances: Dict[str, Instance], links: Sequence[Link],
                    reads: Dict[str, List[Variable]]) -> Schedule:
    """Jacobi: read every output (scenario order), then set every input, then step."""
    targets = {l.target.full for l in links}
    visits = tuple(Visit(n, (), tuple(reads[n])) for n in instances if reads[n])
    late = {n: tuple(v for v in inst.inputs() if v.full in targets) for n, inst in instances.items()}
    return Schedule(visits, late, tuple(instances))


def _record(scenario: Scenario, instances: Dict[str, Instance]) -> Tuple[Variable, ...]:
    if scenario.record is None:
        return tuple(v for inst in instances.values() for v in inst.outputs() if v.type in EXCHANGED)
    out: List[Variable] = []
    seen = set()
    for i, ref in enumerate(scenario.record):
        for v in _expand(instances, ref, f"output.record[{i}] ({ref})"):
            if v.causality not in ("output", "input") or v.type not in EXCHANGED:
                raise SystemError_(f"output.record[{i}] ({ref}): {v.full} is a {v.type} {v.causality}; "
                                   f"only {', '.join(EXCHANGED)} outputs and inputs can be recorded")
            if v.full not in seen:
                seen.add(v.full)
                out.append(v)
    return tuple(out)


def _roles(scenario: Scenario, instances: Dict[str, Instance]):
    roles: Dict[str, Tuple[Variable, ...]] = {}
    notes: List[str] = []
    for role, ref in scenario.roles.items():
        where = f"metrics.{role} ({ref})"
        instance, variable = split_reference(ref)
        if role not in scenario.explicit_roles:
            if instance not in instances or not instances[instance].expand(variable):
                if role != "solver":  # only controllers with a solver have statistics
                    notes.append(f"metrics: no {role} variable {ref!r} in this scenario")
                continue
        found = _expand(instances, ref, where)
        if role == "solver":
            if any(v.type not in ("Real", "Integer") or v.causality != "output" for v in found):
                raise SystemError_(f"{where}: solver statistics must be Real or Integer outputs, got "
                                   f"{[v.full for v in found]}")
            roles[role] = tuple(found)
            continue
        if len(found) != 3 or any(v.type != "Real" or v.causality not in ("output", "input") for v in found):
            raise SystemError_(f"{where}: a metrics role needs 3 Real outputs or inputs "
                               f"(surge, heave, pitch), got {[v.full for v in found]}")
        roles[role] = tuple(found)
    return roles, notes
