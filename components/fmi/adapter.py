"""The thin layer between a :class:`components.component.Component` and FMI 2.0 (pythonfmu).

An FMU script subclasses :class:`ComponentSlave` and declares, as class attributes, its
parameters (:class:`Param`), input ports and output ports (:class:`Port`), and a ``build``
function that turns parameter values into the model object. Everything else is generic and
lives here, so no adapter holds physics:

* every array element of a port becomes one FMI scalar (``eta.x``, ``x_ref[3].depth``);
* every variable carries a unit (declared in ``UnitDefinitions``) and a description;
* outputs are ``initial="exact"`` and ``ModelStructure`` lists each output's dependencies
  (a feedthrough output on the inputs it reads, a state output on none), so that any master
  can order the system;
* outputs at the current communication point are computed on demand from the current inputs
  (direct feedthrough works as FMI 2.0 allows: set inputs, then get outputs);
* get/set FMU state captures the model's hidden state too (``Component.get_state``), as JSON;
* bad input (a non-finite input, an invalid parameter) and model failures are logged with the
  variable, the value and the time before the FMI call fails with an error status.
"""
from __future__ import annotations

import math
import traceback
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Dict, List, Optional, Sequence
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from components.component import Component

# SI base-unit exponents (kg, m, s, rad; "factor" for a scaled unit) of every unit an FMU may use.
UNITS: Dict[str, Dict[str, float]] = {
    "deg": {"rad": 1, "factor": math.pi / 180.0},
    "1": {},
    "m": {"m": 1},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "1/s": {"s": -1},
    "1/m": {"m": -1},
    "Hz": {"s": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg": {"kg": 1},
    "kg.m": {"kg": 1, "m": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "kg/s": {"kg": 1, "s": -1},
    "s/m": {"s": 1, "m": -1},
    "s/rad": {"s": 1, "rad": -1},
    "kg.m2/s": {"kg": 1, "m": 2, "s": -1},
    "N.s2/m2": {"kg": 1, "m": -1},
    "N.m.s2": {"kg": 1, "m": 2},
    "m2": {"m": 2},
    "m2/s2": {"m": 2, "s": -2},
    "m2/s4": {"m": 2, "s": -4},
    "rad2": {"rad": 2},
    "rad2/s2": {"rad": 2, "s": -2},
    "N2": {"kg": 2, "m": 2, "s": -4},
    "W": {"kg": 1, "m": 2, "s": -3},
}


@dataclass(frozen=True)
class Param:
    """An FMU parameter: a scalar, or a vector whose elements are named ``name.label``."""

    name: str
    start: Any
    unit: Any = "1"  # one unit, or one per element of a vector parameter
    description: str = ""
    labels: Sequence[str] = ()
    kind: type = float  # float, int, bool or str

    def fmi_names(self) -> List[str]:
        return [f"{self.name}.{lab}" for lab in self.labels] if self.labels else [self.name]

    def starts(self) -> List[Any]:
        if self.labels:
            if len(self.start) != len(self.labels):
                raise ValueError(f"parameter {self.name}: {len(self.labels)} labels, start {self.start!r}")
            return list(self.start)
        return [self.start]


@dataclass(frozen=True)
class Port:
    """A model port (1-D float array) and the FMI scalars its elements map to.

    ``names`` are the FMI variable names of the elements (default ``port.label``); ``units``
    is one unit for all elements or one per element; ``depends_on`` (outputs only) lists the
    input ports the output reads at the same instant (direct feedthrough).
    """

    name: str
    labels: Sequence[str]
    units: Any = "1"
    description: str = ""
    start: Any = 0.0
    depends_on: Sequence[str] = ()
    names: Optional[Sequence[str]] = None

    def fmi_names(self) -> List[str]:
        if self.names is not None:
            return list(self.names)
        return [f"{self.name}.{lab}" for lab in self.labels]

    def size(self) -> int:
        return len(self.fmi_names())

    def unit_list(self) -> List[str]:
        n = self.size()
        return [self.units] * n if isinstance(self.units, str) else list(self.units)

    def start_list(self) -> List[float]:
        n = self.size()
        return [float(self.start)] * n if np.ndim(self.start) == 0 else [float(v) for v in self.start]


def horizon_port(name: str, fmi_base: str, n_steps: int, labels: Sequence[str], units, description: str,
                 depends_on: Sequence[str] = ()) -> Port:
    """A port holding a horizon of ``n_steps + 1`` rows of ``labels``, flattened row-major,
    exchanged as ``fmi_base[k].label`` for k = 0..n_steps."""
    names = [f"{fmi_base}[{k}].{lab}" for k in range(n_steps + 1) for lab in labels]
    unit = units if isinstance(units, str) else list(units) * (n_steps + 1)
    return Port(name, labels, unit, description, 0.0, depends_on, names)


class ComponentSlave(Fmi2Slave):
    """Generic pythonfmu slave around one :class:`Component`.

    Subclasses set ``PARAMETERS``, ``INPUTS``, ``OUTPUTS``, ``description`` and implement
    ``build(params) -> Component`` (a staticmethod mapping parameter values to the model).
    Parameter values reach ``build`` as a dict name -> scalar, or -> numpy array for vector
    parameters.
    """

    PARAMETERS: ClassVar[Sequence[Param]] = ()
    INPUTS: ClassVar[Sequence[Port]] = ()
    OUTPUTS: ClassVar[Sequence[Port]] = ()
    author = "wave-preview-nmpc contributors"
    license = "MIT"

    @staticmethod
    def build(params: Dict[str, Any]) -> Component:  # pragma: no cover - abstract
        raise NotImplementedError

    @classmethod
    def horizon_steps(cls) -> Optional[int]:
        """Number of horizon steps baked into the variable set, if any (else None)."""
        return None

    # ------------------------------------------------------------------ set-up
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model: Optional[Component] = None
        self._time = 0.0
        self._params: Dict[str, List[Any]] = {p.name: p.starts() for p in self.PARAMETERS}
        self._inputs: Dict[str, np.ndarray] = {p.name: np.array(p.start_list(), dtype=float) for p in self.INPUTS}
        self._outputs: Dict[str, np.ndarray] = {p.name: np.zeros(p.size()) for p in self.OUTPUTS}
        self._dirty = True
        self._meta: Dict[str, tuple] = {}  # FMI name -> (unit, dependency port names)
        # Value reference -> (container, index, kind) of every Real, for the vectorised
        # get_real/set_real below; kind is "param", "input" or "output".
        self._reals: Dict[int, tuple] = {}
        self._get_plans: Dict[tuple, tuple] = {}
        self._set_plans: Dict[tuple, tuple] = {}
        for p in self.PARAMETERS:
            self._register_param(p)
        for port in self.INPUTS:
            self._register_port(port, Fmi2Causality.input)
        for port in self.OUTPUTS:
            self._register_port(port, Fmi2Causality.output)

    def _register_param(self, p: Param) -> None:
        cls = {float: Real, int: Integer, bool: Boolean, str: String}[p.kind]
        values = self._params[p.name]
        for i, name in enumerate(p.fmi_names()):
            def getter(v=values, i=i):
                return v[i]

            def setter(x, v=values, i=i, name=name, kind=p.kind):
                v[i] = kind(x)
            var = cls(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                      initial=Fmi2Initial.exact, description=p.description, getter=getter, setter=setter)
            self.register_variable(var, nested=False)
            if p.kind is float:
                self._reals[var.value_reference] = (values, i, "param", name)
            unit = p.unit if isinstance(p.unit, str) else p.unit[i]
            self._meta[name] = (unit if p.kind is float else None, None)

    def _register_port(self, port: Port, causality: Fmi2Causality) -> None:
        units = port.unit_list()
        for i, name in enumerate(port.fmi_names()):
            if causality == Fmi2Causality.input:
                arr = self._inputs[port.name]

                def getter(a=arr, i=i):
                    return a[i]

                def setter(x, a=arr, i=i, name=name):
                    x = float(x)
                    if not math.isfinite(x):
                        msg = f"input {name} received the non-finite value {x!r} at t = {self._time:g} s"
                        self.log(msg, Fmi2Status.error)
                        raise ValueError(msg)
                    a[i] = x
                    self._dirty = True
                var = Real(name, causality=causality, description=port.description,
                           getter=getter, setter=setter)
                var.start = arr[i]
                deps = None
            else:
                def getter(port_name=port.name, i=i):
                    return self._output_value(port_name, i)
                var = Real(name, causality=causality, description=port.description,
                           initial=Fmi2Initial.exact, getter=getter)
                deps = tuple(port.depends_on)
            self.register_variable(var, nested=False)
            self._meta[name] = (units[i], deps)
            if causality == Fmi2Causality.input:
                self._reals[var.value_reference] = (self._inputs[port.name], i, "input", name)
            else:
                self._reals[var.value_reference] = (self._outputs[port.name], i, "output", name)

    # ------------------------------------------------------------------ FMI calls
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._time = float(start_time)

    @classmethod
    def parameter_values(cls, overrides: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
        """Parameter values for ``build``: the start values, with ``overrides`` given by FMI
        variable name (``"Kp.surge"``) as a master would set them. Unknown names raise."""
        overrides = dict(overrides or {})
        values = {}
        for p in cls.PARAMETERS:
            v = p.starts()
            for i, name in enumerate(p.fmi_names()):
                if name in overrides:
                    v[i] = p.kind(overrides.pop(name))
            values[p.name] = np.array(v, dtype=float) if p.labels and p.kind is float else (list(v) if p.labels else v[0])
        if overrides:
            raise ValueError(f"{cls.__name__} has no parameter(s) {sorted(overrides)}")
        return values

    @classmethod
    def make_model(cls, overrides: Optional[Dict[str, Any]] = None) -> Component:
        """The model this FMU wraps, built in-process from the same parameters."""
        return cls.build(cls.parameter_values(overrides))

    def exit_initialization_mode(self):
        current = {name: v[i] for p in self.PARAMETERS for v in [self._params[p.name]]
                   for i, name in enumerate(p.fmi_names())}
        caught: List[warnings.WarningMessage] = []
        try:
            # A model warns while it builds of a documented fallback (RuntimeWarning): the
            # master sees it as an FMI warning. Other warnings go on to Python's handling.
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", RuntimeWarning)
                self.model = self.make_model(current)
        except Exception as exc:
            self._forward_warnings(caught)
            self._fail(f"invalid parameters: {exc}")
        self._forward_warnings(caught)
        self._dirty = True

    def _forward_warnings(self, caught) -> None:
        for w in caught:
            if issubclass(w.category, RuntimeWarning):
                self.log(f"{self.instance_name}: {w.message}", Fmi2Status.warning)
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)

    def do_step(self, current_time, step_size):
        if self.model is None:
            self._fail("do_step called before initialisation")
        try:
            self.model.advance(float(current_time), float(step_size), self._inputs)
        except Exception as exc:
            self._fail(f"step from t = {current_time:g} s failed: {exc}")
        self._time = float(current_time) + float(step_size)
        self._dirty = True
        return True

    def _refresh_outputs(self) -> None:
        """Outputs at the current time from the current inputs (once per change of either)."""
        if self.model is None or not self._dirty:  # before initialisation: the start values
            return
        try:
            out = self.model.output(self._time, self._inputs)
        except Exception as exc:
            self._fail(f"output at t = {self._time:g} s failed: {exc}")
        for name, arr in self._outputs.items():
            arr[:] = out[name]
        self._dirty = False

    def _output_value(self, port_name: str, i: int) -> float:
        self._refresh_outputs()
        return float(self._outputs[port_name][i])

    # Vectorised fmi2GetReal/fmi2SetReal: one table look-up per value instead of pythonfmu's
    # per-variable getter and type checks (the master exchanges whole blocks each step).
    def get_real(self, vrs):
        key = tuple(vrs)
        plan = self._get_plans.get(key)
        if plan is None:
            try:
                plan = self._get_plans[key] = self._plan(key)
            except KeyError:
                return super().get_real(vrs)
        runs, reads_outputs = plan
        if reads_outputs and self._dirty:
            self._refresh_outputs()
        if len(runs) == 1:
            c, a, b = runs[0]
            return c[a:b].tolist() if isinstance(c, np.ndarray) else c[a:b]
        out = []
        for c, a, b in runs:
            out.extend(c[a:b].tolist() if isinstance(c, np.ndarray) else c[a:b])
        return out

    def _plan(self, vrs):
        """Contiguous runs (container, start, stop) covering ``vrs`` in order."""
        runs = []
        reads_outputs = False
        for vr in vrs:
            c, i, kind, _ = self._reals[vr]
            reads_outputs |= kind == "output"
            if runs and runs[-1][0] is c and runs[-1][2] == i:
                runs[-1][2] = i + 1
            else:
                runs.append([c, i, i + 1])
        return [tuple(r) for r in runs], reads_outputs

    def set_real(self, vrs, values):
        key = tuple(vrs)
        plan = self._set_plans.get(key)
        if plan is None:
            plan = self._set_plans[key] = self._input_plan(key)
        if not plan:                       # parameters, or not settable: value by value
            return self._set_real_each(vrs, values)
        x = np.asarray(values, dtype=float)
        o = 0
        for c, a, b in plan:
            v = x[o:o + b - a]
            o += b - a
            if np.array_equal(c[a:b], v):  # re-sent inputs keep the outputs (_set_real_each)
                continue
            if not np.isfinite(v).all():
                return self._set_real_each(vrs, values)   # names the first bad value
            c[a:b] = v
            self._dirty = True

    def _input_plan(self, vrs):
        """Contiguous runs (array, start, stop) when every vr is an input, else ()."""
        if any(self._reals.get(vr, (None, 0, "none"))[2] != "input" for vr in vrs):
            return ()
        return self._plan(vrs)[0]

    def _set_real_each(self, vrs, values):
        reals = self._reals
        for vr, x in zip(vrs, values):
            entry = reals.get(vr)
            if entry is None or entry[2] == "output":
                raise TypeError(f"variable with valueReference={vr} is not a settable Real")
            c, i, kind, name = entry
            if kind == "input":
                # Outputs are a function of the inputs: setting the same value again (a master
                # re-sends every input before the step) keeps the computed outputs. A NaN is
                # never equal, so it always reaches the check.
                if c[i] == x:
                    continue
                if not math.isfinite(x):
                    msg = f"input {name} received the non-finite value {x!r} at t = {self._time:g} s"
                    self.log(msg, Fmi2Status.error)
                    raise ValueError(msg)
                self._dirty = True
            c[i] = float(x)

    def _fail(self, msg: str):
        """Log (so the master can show it) and raise (pythonfmu turns it into an error status)."""
        self.log(f"{self.instance_name}: {msg}", Fmi2Status.error)
        detail = traceback.format_exc()
        if detail and not detail.startswith("NoneType"):
            self.log(detail, Fmi2Status.error, category="logAll")
        raise RuntimeError(msg)

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> Dict[str, Any]:
        return {
            "time": self._time,
            "params": {k: list(v) for k, v in self._params.items()},
            "inputs": {k: v.tolist() for k, v in self._inputs.items()},
            "model": self.model.get_state() if self.model is not None else None,
        }

    def _set_fmu_state(self, state: Dict[str, Any]):
        self._time = float(state["time"])
        for k, v in state["params"].items():
            self._params[k][:] = v
        for k, v in state["inputs"].items():
            self._inputs[k][:] = v
        if state["model"] is not None:
            if self.model is None:
                self.exit_initialization_mode()
            self.model.set_state(state["model"])
        self._dirty = True

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options: Dict[str, str] = dict()) -> Element:
        """pythonfmu's description plus units, output dependencies and state options."""
        root = super().to_xml(model_options)
        used = sorted({u for u, _ in self._meta.values() if u is not None})
        unknown = [u for u in used if u not in UNITS]
        if unknown:
            raise ValueError(f"{type(self).__name__}: undeclared unit(s) {unknown}; add them to UNITS")
        unit_defs = Element("UnitDefinitions")
        for u in used:
            unit = SubElement(unit_defs, "Unit", {"name": u})
            if UNITS[u]:
                SubElement(unit, "BaseUnit", {k: (repr(e) if k == "factor" else str(e)) for k, e in UNITS[u].items()})
            else:
                SubElement(unit, "BaseUnit")
        # UnitDefinitions precedes LogCategories/ModelVariables in the FMI 2.0 schema.
        children = list(root)
        insert_at = next(i for i, c in enumerate(children) if c.tag in ("LogCategories", "DefaultExperiment", "ModelVariables"))
        root.insert(insert_at, unit_defs)

        index = {}
        port_of = {}
        for i, sv in enumerate(root.find("ModelVariables")):
            name = sv.get("name")
            index[name] = i + 1
            unit, _ = self._meta[name]
            if unit is not None:
                sv[0].set("unit", unit)
        for port in self.INPUTS:
            port_of[port.name] = [index[n] for n in port.fmi_names()]
        outputs = root.find("ModelStructure/Outputs")
        if outputs is not None:
            by_index = {v: k for k, v in index.items()}
            for unknown_el in outputs:
                name = by_index[int(unknown_el.get("index"))]
                deps = self._meta[name][1]
                refs = sorted(i for d in deps for i in port_of[d])
                unknown_el.set("dependencies", " ".join(map(str, refs)))
                unknown_el.set("dependenciesKind", " ".join(["dependent"] * len(refs)))
        return root


# Horizon slots every horizon port carries (rows k = 0..HORIZON_MAX): a controller or predictor
# with N <= HORIZON_MAX uses the first N + 1 rows, so that FMUs built once serve any N.
HORIZON_MAX = 50

POSE_LABELS = ("x", "depth", "theta")
POSE_UNITS = ("m", "m", "rad")
STATE_LABELS = ("x", "depth", "theta", "u", "w", "q")
STATE_UNITS = ("m", "m", "rad", "m/s", "m/s", "rad/s")
VELOCITY_LABELS = ("u", "w", "q")
VELOCITY_UNITS = ("m/s", "m/s", "rad/s")
DOF_LABELS = ("surge", "heave", "pitch")
LOAD_LABELS = ("X", "Z", "M")
LOAD_UNITS = ("N", "N", "N.m")
