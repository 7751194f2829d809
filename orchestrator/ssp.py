"""A scenario as an SSP 1.0 archive (System Structure and Parameterization), and back.

:func:`export` writes the checked system of a scenario (:mod:`orchestrator.system`) as a
``.ssp`` file that other co-simulation tools load (libcosim, OMSimulator, ...); :func:`load`
reads such a file back into a :class:`orchestrator.scenario.Scenario`, which the master runs
as it runs a TOML scenario (``python -m orchestrator run FILE.ssp``). The XML is written with
``pyssp-standard``'s classes (with two fix-ups in lxml, below) and checked against the SSP 1.0
schemas it ships, on writing and on reading.

What the archive holds
----------------------
``SystemStructure.ssd`` (``ssd:SystemStructureDescription version="1.0"``, named after the
scenario, its ``description``):

* one ``ssd:System`` with one ``ssd:Component`` per FMU instance, in scenario order (it breaks
  ties of the Gauss-Seidel order), ``source="resources/<FMU>.fmu"``. Its ``ssd:Connectors``
  list every input, output and parameter of the FMU with its type and unit, because SSP tools
  (libcosim among them) resolve connections through the declared connectors only;
* one ``ssd:Connection`` per scalar link: a scenario connection between ports
  (``vehicle.eta -> waves.eta``) becomes one connection per element (``eta.x -> eta.x``, ...),
  since SSP 1.0 connects scalar connectors;
* per component an ``ssd:ParameterBinding`` whose ``source`` is
  ``resources/<instance>.ssv``, an ``ssv:ParameterSet`` with every parameter value the
  scenario sets on that instance: its own ``parameters`` and the bound scenario-level values
  (sea state, wave and noise seeds, geometry, mission timing, ``dt``), typed as the FMU
  declares them (a choice, ``sea_state = "W2"``, as the Integer value of its item, read back
  as the name). Reals are written with ``repr`` (17 significant digits), so they read back
  bit for bit. One file per instance, not one file with prefixed names, because SSP tools
  (libcosim) apply a component's parameter set by plain variable names; every set is named
  after the scenario, so that a master that applies sets by a name chosen at start applies
  all of them with one name;
* on the system, OpenModelica's annotation (``type="org.openmodelica"``,
  ``oms:SimulationInformation/oms:FixedStepMaster description="oms-ma" stepSize=...``), from
  which OMSimulator's importer takes the system's type and step;
* ``ssd:Units`` for every unit a connector uses (the FMUs' base-unit definitions), placed
  before ``ssd:DefaultExperiment`` as the schema orders them (pyssp-standard writes it last);
* ``ssd:DefaultExperiment`` with ``startTime`` and ``stopTime`` and two annotations:

  - ``type="com.opensimulationplatform"``: ``osp:Algorithm/osp:FixedStepAlgorithm
    baseStepSize``, the communication step, which libcosim reads (without it libcosim has no
    algorithm for the file) and the master too (the one place the step is written);
  - ``type="org.wave-preview-nmpc.scenario"``, this project's own: what a TOML scenario
    carries and SSP has no place for, ``wpn:Scenario`` with the attributes ``warmup`` and
    ``algorithm``, a ``wpn:Record variable="..."`` per ``output.record`` entry
    (none: every output is recorded) and a ``wpn:Metric role="..." variable="..."`` per
    ``[metrics]`` entry given in the scenario. libcosim has no choice of algorithm: it
    exchanges values Jacobi style, which the master's ``--algorithm jacobi`` reproduces
    (:mod:`orchestrator.master`). ``algorithm`` is also the master the archive is made for:
    ``export(..., master="jacobi")`` sets the controllers' lag compensation for it.

Every namespace is declared on the root element: libcosim's XML reader treats a namespace
declaration on an inner element as an attribute and then misreads the annotation.

``resources/`` also holds each FMU file once (instances of one FMU share it).

Reading an archive (:func:`load`)
---------------------------------
The archive is extracted to a folder, the SSD (and each referenced SSV) is checked against
the schema and read into the scenario structures: instances with the extracted FMU paths and
their parameter values (later bindings of a component override earlier ones, as SSP says),
connections, the experiment (the step from the OSP annotation, 0.1 s without one). Without
this project's annotation (an archive from another tool) the TOML defaults apply: warm-up =
start, Gauss-Seidel, every output recorded, the default metrics roles. The scenario-level sections (``[sea]``, ``[noise]``,
``[geometry]``) are not stored: their values are in the parameter sets. They are read back
from the parameters they are bound to, when all the instances that set one agree on its
value (the run summary reports the seeds from there), and then bound as in a TOML scenario:
to a parameter of that name an instance declares and its parameter sets leave out (an
exported archive leaves none out).

A binding's ``prefix`` is honoured (names without it are skipped, the prefix is removed).
Not supported, and refused with a message naming the element and its line: nested systems,
components that are not FMUs, sources outside the archive or relative to the component
(``sourceBase="component"``), system-level parameter bindings, parameter mappings,
connections with a transformation or to the system's own connectors. A parameter-set entry
the FMU does not declare as a parameter is an error (SSP allows a tool to ignore it; the
master refuses it so that a typo cannot pass silently, as it does for a TOML scenario).

What is wrong with the archive itself raises :class:`SspError` (a :class:`ScenarioError`, so
the CLI exits with status 2) naming the archive, the member and, where there is one, the
line. What only the FMUs' model descriptions reveal (a connector the FMU does not have, a
parameter of the wrong type) is found when the master checks the system
(:mod:`orchestrator.system`), as for a TOML scenario; the CLI then prefixes the message with
the archive and ``SystemStructure.ssd`` ("connection 3" is the third ``ssd:Connection``).
"""
from __future__ import annotations

import functools
import math
import shutil
import tempfile
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

from lxml import etree as ET

from . import scenario as scenario_mod
from .scenario import Scenario, ScenarioError
from .system import Instance, System, build_system

SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSV_TYPE = "application/x-ssp-parameter-set"
OSP_TYPE = "com.opensimulationplatform"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OMS_TYPE = "org.openmodelica"
# OMSimulator matches its annotation's elements by their qualified names (oms:...), so the
# prefix is part of the format.
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
OWN_TYPE = "org.wave-preview-nmpc.scenario"
OWN_NS = "urn:wave-preview-nmpc:ssp-scenario:1"
GENERATOR = "wave-preview-nmpc (orchestrator.ssp)"

_BASE_UNIT = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


class SspError(ScenarioError):
    """An SSP archive that cannot be read or written (the message says what and where)."""


# ---------------------------------------------------------------------------- helpers
def _ns() -> Dict[str, str]:
    from pyssp_standard.standard import ModelicaStandard

    return dict(ModelicaStandard.namespaces)


@functools.lru_cache(maxsize=None)
def _schema(kind: str):
    """The SSP 1.0 schema ``kind`` ("ssd" or "ssv") shipped with pyssp-standard."""
    import xmlschema
    from pyssp_standard.standard import ModelicaStandard

    if kind == "ssd":   # the XSD 1.1 flavour of the SSP 1.0 SSD schema, as pyssp-standard uses it
        return xmlschema.XMLSchema11(str(ModelicaStandard.schemas["ssd11"]))
    return xmlschema.XMLSchema10(str(ModelicaStandard.schemas[kind]))


def validate(path, kind: str, where: str = ""):
    """Check the XML file ``path`` against the SSP 1.0 schema ``kind`` ("ssd" or "ssv") and
    return its lxml tree; raise :class:`SspError` naming ``where`` (default: the path), the
    element and the line."""
    import xmlschema

    where = where or str(path)
    try:
        tree = ET.parse(str(path))   # lxml, so that an invalid element has its line
    except ET.XMLSyntaxError as exc:
        raise SspError(f"{where}: not well-formed XML: {exc}") from None
    try:
        _schema(kind).validate(tree)
        return tree
    except xmlschema.XMLSchemaValidationError as exc:
        line = getattr(getattr(exc, "elem", None), "sourceline", None)
        at = f" line {line}" if line else ""
        raise SspError(f"{where}{at}: not valid SSP 1.0 ({kind.upper()} schema): {exc.reason} "
                       f"(at {exc.path})") from None
    except (xmlschema.XMLSchemaException, SyntaxError) as exc:   # includes XML parse errors
        raise SspError(f"{where}: not a well-formed SSP 1.0 {kind.upper()} file: {exc}") from None


def _real(x: float) -> str:
    return repr(float(x))


def _value_text(fmi_type: str, value: Any) -> str:
    if fmi_type == "Real":
        return _real(value)
    if fmi_type == "Boolean":
        return "true" if value else "false"
    return str(int(value)) if fmi_type in ("Integer", "Enumeration") else str(value)


# ---------------------------------------------------------------------------- export
def export(scenario: Union[Scenario, str, Path], ssp_path, fmu_dir=None,
           log: Optional[Callable[[str], None]] = None, master: Optional[str] = None) -> System:
    """Write ``scenario`` (a :class:`Scenario` or a path to its TOML file) as the SSP 1.0
    archive ``ssp_path`` (module docstring); the FMUs are built first if needed. Returns the
    checked system that was written. Scenario errors raise :class:`ScenarioError` before
    anything is written.

    ``master`` is the master the archive is made for: ``"jacobi"`` (libcosim, and any master
    that reads every output before it sets an input) sets the controllers' lag compensation
    to the two steps of delay such a master adds (``lag_steps`` = :data:`JACOBI_LAG_STEPS`,
    where the scenario leaves it unset) and the algorithm to Jacobi; ``"gauss-seidel"`` (or
    None) exports the scenario as it is. The annotation records it."""
    if not isinstance(scenario, Scenario):
        scenario = scenario_mod.load(scenario)
    if master not in (None,) + scenario_mod.ALGORITHMS:
        raise SspError(f"master must be one of {list(scenario_mod.ALGORITHMS)}, got {master!r}")
    if master is not None:
        scenario = scenario.with_algorithm(master)
    system = build_system(scenario, fmu_dir=fmu_dir, log=log)
    if master == "jacobi":
        _compensate_lag(system, log)
    ssp_path = Path(ssp_path)
    with tempfile.TemporaryDirectory(prefix="wave_nmpc_ssp_") as tmp:
        root = Path(tmp) / "archive"
        (root / "resources").mkdir(parents=True)
        sources = _copy_fmus(system, root / "resources")
        for name, inst in system.instances.items():
            ssv = root / "resources" / f"{name}.ssv"
            _write_ssv(inst, ssv, system.scenario.name)
            validate(ssv, "ssv", f"{ssv.name} of instance {name}")
        ssd = root / SSD_NAME
        _write_ssd(system, sources, ssd)
        validate(ssd, "ssd", SSD_NAME)
        partial = ssp_path.with_name(ssp_path.name + ".partial")
        try:
            ssp_path.parent.mkdir(parents=True, exist_ok=True)
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
                z.write(ssd, SSD_NAME)
                for f in sorted((root / "resources").iterdir()):
                    z.write(f, f"resources/{f.name}")
            partial.replace(ssp_path)
        except OSError as exc:
            partial.unlink(missing_ok=True)
            raise SspError(f"cannot write the SSP file {str(ssp_path)!r}: {exc.strerror or exc}") from None
    return system


# The steps of exchange delay between a measurement and the command acting on the vehicle that
# a Jacobi master adds in the controller loops (docs/fmi/jacobi.md): the lag compensation of
# the controllers (components.control.lag) an archive made for such a master sets.
JACOBI_LAG_STEPS = 2


def _compensate_lag(system: System, log) -> None:
    """Set ``lag_steps`` on every instance that declares it and whose scenario leaves it unset."""
    for name, inst in system.instances.items():
        v = inst.variables.get("lag_steps")
        if v is None or v.causality != "parameter":
            continue
        if "lag_steps" in system.scenario.fmus[name].parameters:
            if log:
                log(f"fmus.{name}: lag_steps = {inst.parameters['lag_steps']} as the scenario sets it "
                    f"(a Jacobi master needs {JACOBI_LAG_STEPS})")
            continue
        inst.parameters["lag_steps"] = JACOBI_LAG_STEPS


def _copy_fmus(system: System, dest: Path) -> Dict[str, str]:
    """Copy each FMU file once into ``dest``; instance -> its ``source`` in the SSD."""
    by_path: Dict[Path, str] = {}
    out: Dict[str, str] = {}
    for name, inst in system.instances.items():
        path = inst.path.resolve()
        if path not in by_path:
            stem, n = path.stem, 1
            file = f"{stem}.fmu"
            while (dest / file).exists():   # another FMU file of the same name
                n += 1
                file = f"{stem}_{n}.fmu"
            shutil.copyfile(path, dest / file)
            by_path[path] = file
        out[name] = f"resources/{by_path[path]}"
    return out


def _write_ssv(inst: Instance, path: Path, set_name: str) -> None:
    from pyssp_standard import SSV

    units = _unit_definitions([inst])
    with SSV(path, mode="w") as ssv:
        ssv.ssv_elem.name = set_name
        ssv.ssv_elem.top_level_metadata.generationTool = GENERATOR
        for pname, value in inst.parameters.items():
            var = inst.variables[pname]
            ptype = "Integer" if var.type == "Enumeration" else var.type
            unit = var.unit if var.type == "Real" and var.unit in units else None
            ssv.add_parameter(pname, ptype, value=_value_text(var.type, value), unit=unit)
            typed = ssv.parameters[-1]["type_value"]
            typed.parameter = {k: v for k, v in typed.parameter.items() if v is not None}
            if unit is not None and unit not in ssv.units:
                ssv.units.add_unit(units[unit])


def _connector(variable):
    from pyssp_standard.common_content_ssc import TypeBoolean, TypeInteger, TypeReal, TypeString
    from pyssp_standard.ssd import Connector

    kind = {"Real": lambda: TypeReal(variable.unit), "Integer": TypeInteger,
            "Enumeration": TypeInteger, "Boolean": TypeBoolean, "String": TypeString}[variable.type]()
    return Connector(name=variable.name, kind=variable.causality, type_=kind)


def _unit_definitions(instances) -> Dict[str, Any]:
    """Unit name -> its SSP ``ssc:Unit`` (from the FMUs' base-unit definitions)."""
    from pyssp_standard.unit import BaseUnit, Unit

    units: Dict[str, Any] = {}
    for inst in instances:
        for u in inst.model_description.unitDefinitions:
            if u.name in units:
                continue
            b = u.baseUnit
            base: Dict[str, Any] = {}
            if b is not None:
                base = {k: getattr(b, k) for k in _BASE_UNIT if getattr(b, k, 0)}
                if getattr(b, "factor", 1.0) != 1.0:
                    base["factor"] = float(b.factor)
                if getattr(b, "offset", 0.0) != 0.0:
                    base["offset"] = float(b.offset)
            units[u.name] = Unit(u.name, base_unit=BaseUnit(base))
    return units


def _units(system: System):
    """The ``ssd:Units`` entries of every unit a Real connector uses."""
    used = {v.unit for inst in system.instances.values() for v in inst.variables.values()
            if v.type == "Real" and v.unit and v.causality in ("input", "output", "parameter")}
    units = _unit_definitions(system.instances.values())
    return [units[n] for n in sorted(used) if n in units]


def _annotations(scenario: Scenario):
    """The OSP algorithm annotation and this project's scenario annotation."""
    from pyssp_standard import Annotation

    exp = scenario.experiment
    osp = Annotation(OSP_TYPE)
    algorithm = ET.SubElement(osp.root, f"{{{OSP_NS}}}Algorithm")
    ET.SubElement(algorithm, f"{{{OSP_NS}}}FixedStepAlgorithm", baseStepSize=_real(exp.step))
    own = Annotation(OWN_TYPE)
    # algorithm: the master the archive is made for (its parameters set for it)
    elem = ET.SubElement(own.root, f"{{{OWN_NS}}}Scenario", warmup=_real(exp.warmup),
                         algorithm=exp.algorithm)
    for ref in scenario.record or ():
        ET.SubElement(elem, f"{{{OWN_NS}}}Record", variable=ref)
    for role in scenario.explicit_roles:
        ET.SubElement(elem, f"{{{OWN_NS}}}Metric", role=role, variable=scenario.roles[role])
    return osp, own


def _oms_annotation(scenario: Scenario):
    """OMSimulator's system annotation: a weakly coupled system stepped by its fixed-step
    master ("oms-ma") with the communication step. Its importer takes the system's type from
    it; without it the command-line tool refuses the archive."""
    from pyssp_standard import Annotation

    oms = Annotation(OMS_TYPE)
    info = ET.SubElement(ET.SubElement(oms.root, f"{{{OMS_NS}}}Annotations"), f"{{{OMS_NS}}}SimulationInformation")
    ET.SubElement(info, f"{{{OMS_NS}}}FixedStepMaster", description="oms-ma",
                  stepSize=_real(scenario.experiment.step), relativeTolerance="0.0001")
    return oms


def _write_ssd(system: System, sources: Dict[str, str], path: Path) -> None:
    from pyssp_standard import SSD, Connection
    from pyssp_standard.ssd import Component, DefaultExperiment, ParameterBinding
    from pyssp_standard.ssd import System as SspSystem

    scenario = system.scenario
    with SSD(path, mode="w") as ssd:
        ssd.name = scenario.name
        ssd.version = "1.0"
        ssd.base_element.description = scenario.description
        ssd.top_level_metadata.generationTool = GENERATOR
        top = SspSystem(name=scenario.name)
        for name, inst in system.instances.items():
            comp = Component()
            comp.name = name
            comp.component_type = FMU_TYPE
            comp.source = sources[name]
            comp.connectors = [_connector(v) for v in inst.variables.values()
                               if v.causality in ("input", "output", "parameter")]
            comp.parameter_bindings = [ParameterBinding(source=f"resources/{name}.ssv")]
            top.elements.append(comp)
        for link in system.links:
            top.connections.append(Connection(
                start_element=link.source.instance, start_connector=link.source.name,
                end_element=link.target.instance, end_connector=link.target.name))
        top.annotations.add_annotation(_oms_annotation(scenario))
        ssd.system = top
        for unit in _units(system):
            ssd.units.add_unit(unit)
        exp = DefaultExperiment()
        exp.start_time = _real(scenario.experiment.start)
        exp.stop_time = _real(scenario.experiment.stop)
        for annotation in _annotations(scenario):
            exp.annotations.add_annotation(annotation)
        ssd.default_experiment = exp
    # Every namespace on the root element (module docstring), and ssd:Units before
    # ssd:DefaultExperiment as the schema orders them (pyssp-standard writes it last).
    tree = ET.parse(str(path), ET.XMLParser(remove_blank_text=True))
    doc = tree.getroot()
    units_elem = doc.find(f"{{{_ns()['ssd']}}}Units")
    exp_elem = doc.find(f"{{{_ns()['ssd']}}}DefaultExperiment")
    if units_elem is not None and exp_elem is not None:
        exp_elem.addprevious(units_elem)
    ET.cleanup_namespaces(tree, top_nsmap={"ssd": _ns()["ssd"], "ssc": _ns()["ssc"],
                                           "osp": OSP_NS, "oms": OMS_NS, "wpn": OWN_NS})
    tree.write(str(path), pretty_print=True, encoding="utf-8", xml_declaration=True)


# ---------------------------------------------------------------------------- load
def load(ssp_path, workdir) -> Scenario:
    """Read the SSP archive ``ssp_path`` into a scenario (module docstring). Its files are
    extracted into the existing folder ``workdir``, which must outlive the run (the FMU
    paths point into it)."""
    ssp_path = Path(ssp_path)
    label = str(ssp_path)
    if not ssp_path.exists():
        raise SspError(f"SSP file {label!r} does not exist")
    if not ssp_path.is_file():
        raise SspError(f"SSP file {label!r} is not a file")
    from .archives import ArchiveError, extract

    try:
        with zipfile.ZipFile(ssp_path) as z:
            names = set(z.namelist())
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError) as exc:
        raise SspError(f"{label}: not an SSP archive (not a readable zip file: {exc})") from None
    except OSError as exc:
        raise SspError(f"{label}: cannot be read or extracted: {exc.strerror or exc}") from None
    if SSD_NAME not in names:
        raise SspError(f"{label}: not an SSP archive: it has no {SSD_NAME} at its root "
                       f"(members: {sorted(names)[:10]})")
    dest = Path(workdir) / "ssp"
    try:   # within the limits of orchestrator.archives (a zip bomb is refused)
        extract(ssp_path, dest, label, "SSP")
    except ArchiveError as exc:
        raise SspError(str(exc) if str(exc).startswith(label) else f"{label}: {exc}") from None
    return _read(dest, label, ssp_path.resolve())


def _read(root: Path, label: str, source: Path) -> Scenario:

    ns = _ns()
    where = f"{label}: {SSD_NAME}"
    doc = validate(root / SSD_NAME, "ssd", where).getroot()

    def at(elem) -> str:
        return f"{where} line {elem.sourceline}"

    def q(prefix: str, tag: str) -> str:
        return f"{{{ns[prefix]}}}{tag}"

    system = doc.find(q("ssd", "System"))
    if system.find(q("ssd", "ParameterBindings")) is not None:
        raise SspError(f"{at(system.find(q('ssd', 'ParameterBindings')))}: parameter bindings "
                       f"of the system are not supported (bind parameter sets to each component)")
    fmus: Dict[str, Dict[str, Any]] = {}
    elements = system.find(q("ssd", "Elements"))
    for elem in (elements if elements is not None else ()):
        if not isinstance(elem.tag, str):
            continue
        if elem.tag != q("ssd", "Component"):
            raise SspError(f"{at(elem)}: element {ET.QName(elem).localname} "
                           f"{elem.get('name')!r} is not supported (only FMU components)")
        name = elem.get("name")
        ctype = elem.get("type", FMU_TYPE)
        if ctype != FMU_TYPE:
            raise SspError(f"{at(elem)}: component {name!r} is of type {ctype!r}; only FMUs "
                           f"({FMU_TYPE}) are supported")
        if name in fmus:
            raise SspError(f"{at(elem)}: a second component named {name!r}")
        fmu = _member(root, elem.get("source"), f"{at(elem)}: component {name!r}: source", ".fmu")
        params: Dict[str, Any] = {}
        bindings = elem.find(q("ssd", "ParameterBindings"))
        for binding in (bindings if bindings is not None else ()):
            if isinstance(binding.tag, str):
                params.update(_binding(root, binding, f"{at(binding)}: component {name!r}"))
        params = _item_names(params, fmu)
        # relative to the extracted archive, the scenario's base folder (the summary shows
        # the archive's own source)
        fmus[name] = {"fmu": fmu.relative_to(root).as_posix(), "parameters": params}

    connections: List[Dict[str, str]] = []
    conns = system.find(q("ssd", "Connections"))
    for conn in (conns if conns is not None else ()):
        if not isinstance(conn.tag, str):
            continue
        if any(isinstance(c.tag, str) and c.tag.startswith(f"{{{ns['ssc']}}}")
               and c.tag.endswith("Transformation") for c in conn):
            raise SspError(f"{at(conn)}: connections with a transformation are not supported")
        ends = [conn.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector")]
        if not ends[0] or not ends[2]:
            raise SspError(f"{at(conn)}: connections to the system's own connectors are not "
                           f"supported (give startElement and endElement)")
        connections.append({"from": f"{ends[0]}.{ends[1]}", "to": f"{ends[2]}.{ends[3]}"})

    experiment, output, metrics = _experiment(doc, ns, where)
    data: Dict[str, Any] = {"name": doc.get("name"), "experiment": experiment, "fmus": fmus,
                            "connections": connections}
    if doc.get("description"):
        data["description"] = doc.get("description")
    if output is not None:
        data["output"] = {"record": output}
    if metrics:
        data["metrics"] = metrics
    data.update(_scenario_values(fmus))
    try:
        return scenario_mod.parse(data, default_name=doc.get("name"), base_dir=root, source=source)
    except ScenarioError as exc:
        raise SspError(f"{where}: {exc}") from None


def _member(root: Path, rel: Optional[str], where: str, suffix: str) -> Path:
    """The extracted file of an archive-relative reference (a ``source`` attribute)."""
    if not rel:
        raise SspError(f"{where} is missing")
    if rel.startswith("./"):
        rel = rel[2:]
    pure = PurePosixPath(rel)
    if ":" in rel or pure.is_absolute() or ".." in pure.parts:
        raise SspError(f"{where} {rel!r} is not a file inside the archive (only relative paths "
                       f"such as resources/X{suffix} are supported)")
    path = root.joinpath(*pure.parts)
    if not path.is_file():
        raise SspError(f"{where} {rel!r}: no such file in the archive")
    return path


def _binding(root: Path, binding, where: str) -> Dict[str, Any]:
    """The parameter values of one ``ssd:ParameterBinding`` (its SSV file or inline set)."""
    ns = _ns()
    btype = binding.get("type", SSV_TYPE)
    if btype != SSV_TYPE:
        raise SspError(f"{where}: parameter binding of type {btype!r} is not supported ({SSV_TYPE})")
    if binding.find(f"{{{ns['ssd']}}}ParameterMapping") is not None:
        raise SspError(f"{where}: parameter mappings are not supported")
    if binding.get("sourceBase", "SSD") != "SSD":
        raise SspError(f"{where}: parameter binding with sourceBase={binding.get('sourceBase')!r} "
                       f"is not supported (sources relative to the SSD only)")
    prefix = binding.get("prefix", "")
    if binding.get("source"):
        path = _member(root, binding.get("source"), f"{where}: parameter binding source", ".ssv")
        label = f"{where}: {binding.get('source')}"
        pset = validate(path, "ssv", label).getroot()
    else:
        label = where
        pset = binding.find(f"{{{ns['ssd']}}}ParameterValues/{{{ns['ssv']}}}ParameterSet")
        if pset is None:
            return {}
    values: Dict[str, Any] = {}
    for p in pset.iterfind(f"{{{ns['ssv']}}}Parameters/{{{ns['ssv']}}}Parameter"):
        name = p.get("name")
        if prefix:
            if not name.startswith(prefix):
                continue
            name = name[len(prefix):]
        typed = [c for c in p if isinstance(c.tag, str) and c.tag.startswith(f"{{{ns['ssv']}}}")]
        kind = ET.QName(typed[0]).localname if typed else "?"
        text = typed[0].get("value") if typed else None
        here = f"{label} line {p.sourceline}: parameter {name!r}"
        if kind == "Real":
            value: Any = float(text)
            if not math.isfinite(value):
                raise SspError(f"{here}: value must be finite, got {text!r}")
        elif kind in ("Integer", "Enumeration"):
            value = int(text)
        elif kind == "Boolean":
            value = text.strip() in ("true", "1")
        elif kind == "String":
            value = text
        else:
            raise SspError(f"{here}: values of type {kind} are not supported")
        values[name] = value
    return values


def _item_names(params: Dict[str, Any], fmu: Path) -> Dict[str, Any]:
    """``params`` with each choice's value replaced by its item's name, the text form a TOML
    scenario gives (values that are no item stay, for the system's check to refuse)."""
    from .system import choice_items

    items = choice_items(fmu)
    out = dict(params)
    for name, value in params.items():
        names = {v: n for n, v in items.get(name, {}).items()}
        if isinstance(value, int) and value in names:
            out[name] = names[value]
    return out


def _experiment(doc, ns: Dict[str, str], where: str) -> Tuple[Dict[str, Any], Optional[list], Dict[str, str]]:
    """[experiment], output.record and [metrics] from the DefaultExperiment and annotations."""
    exp_elem = doc.find(f"{{{ns['ssd']}}}DefaultExperiment")
    if exp_elem is None or exp_elem.get("stopTime") is None:
        raise SspError(f"{where}: the master needs ssd:DefaultExperiment with a stopTime")
    experiment: Dict[str, Any] = {"start": float(exp_elem.get("startTime", "0")),
                                  "stop": float(exp_elem.get("stopTime"))}
    record: Optional[list] = None
    metrics: Dict[str, str] = {}
    own = None
    for annotation in exp_elem.iterfind(f"{{{ns['ssd']}}}Annotations/{{{ns['ssc']}}}Annotation"):
        if annotation.get("type") == OSP_TYPE:
            fixed = annotation.find(f"{{{OSP_NS}}}Algorithm/{{{OSP_NS}}}FixedStepAlgorithm")
            if fixed is not None and fixed.get("baseStepSize") is not None:
                try:
                    experiment["step"] = float(fixed.get("baseStepSize"))
                except ValueError:
                    raise SspError(f"{where} line {fixed.sourceline}: baseStepSize must be a "
                                   f"number, got {fixed.get('baseStepSize')!r}") from None
        elif annotation.get("type") == OWN_TYPE:
            own = annotation.find(f"{{{OWN_NS}}}Scenario")
    if own is not None:
        if own.get("warmup") is not None:
            try:
                experiment["warmup"] = float(own.get("warmup"))
            except ValueError:
                raise SspError(f"{where} line {own.sourceline}: {OWN_TYPE} annotation: warmup "
                               f"must be a number, got {own.get('warmup')!r}") from None
        if own.get("algorithm") is not None:
            experiment["algorithm"] = own.get("algorithm")
        records = own.findall(f"{{{OWN_NS}}}Record")
        if records:
            record = [r.get("variable", "") for r in records]
        for m in own.findall(f"{{{OWN_NS}}}Metric"):
            metrics[m.get("role", "")] = m.get("variable", "")
    return experiment, record, metrics


def _scenario_values(fmus: Dict[str, Dict[str, Any]]) -> Dict[str, Dict[str, Any]]:
    """[sea], [noise], [geometry], [physics] read back from the parameters they are bound to
    (for the summary; [physics] also so that the instances' physics parameters agree with
    it): a value every instance that has one of its parameters agrees on."""
    out: Dict[str, Dict[str, Any]] = {}
    for binding in scenario_mod.BINDINGS:
        section, _, key = binding.source.partition(".")
        if section not in ("sea", "noise", "geometry", "physics"):
            continue
        found = {repr(spec["parameters"][t]): spec["parameters"][t] for spec in fmus.values()
                 for t in binding.targets if t in spec["parameters"]}
        if len(found) == 1:
            out.setdefault(section, {})[key] = next(iter(found.values()))
    return out
