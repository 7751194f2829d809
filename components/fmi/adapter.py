"""The thin layer between a :class:`components.component.Component` and FMI 2.0 (pythonfmu).

An FMU script subclasses :class:`ComponentSlave` and declares, as class attributes, its
parameters (:class:`Param`), input ports and output ports (:class:`Port`), and a ``build``
function that turns parameter values into the model object. Everything else is generic and
lives here, so no adapter holds physics:

* every array element of a port becomes one FMI scalar (``eta.x``, ``x_ref[3].depth``);
* all inputs live in one array and all outputs in another (each port a view of its block),
  so a master's ``fmi2SetReal`` / ``fmi2GetReal`` of a whole block is one slice; the
  computed outputs are kept per set of input values until the time, the state or a parameter
  changes, so re-sent equal inputs, or inputs set back to values read with before, keep them
  (one model evaluation per communication point and set of inputs, in any order of calls);
* every variable carries a unit (declared in ``UnitDefinitions``) and a description;
* outputs are ``initial="calculated"``, right from Initialization Mode on (the model is built
  from the parameters set so far when a master first reads them), and ``ModelStructure``
  lists each output's dependencies (a feedthrough output on the inputs it reads, a state
  output on none), so that any master can order the system;
* outputs at the current communication point are computed on demand from the current inputs
  (direct feedthrough works as FMI 2.0 allows: set inputs, then get outputs);
* the model description tells what the FMU does: a ``DefaultExperiment`` (step 0.1 s),
  ``canHandleVariableCommunicationStepSize`` false for a discrete-time model, which refuses
  any other step;
* get/set FMU state captures the model's hidden state too (``Component.get_state``), as JSON;
* bad input (a non-finite input, an invalid parameter, a late parameter change, a wrong step)
  and model failures are logged with the variable, the value and the time, and the next step
  is refused with fmi2Discard; no call ever returns fmi2Fatal (:class:`ComponentSlave`);
* no CasADi object outlives the host's exit (:mod:`components.fmi.teardown`).
"""
from __future__ import annotations

import math
import traceback
import warnings
import weakref
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Dict, List, Optional, Sequence
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from .. import __version__
from ..component import Component
from . import teardown

# The VendorAnnotations tool whose <Choices><Choice variable=...><Item name=... value=.../>
# elements list the items of each choice parameter (Param.choices).
CHOICES_TOOL = "org.wave-preview-nmpc.choices"


def choice_items(xml_root) -> Dict[str, Dict[str, int]]:
    """Variable -> item name -> value of every choice of a model description (an ElementTree
    root): this project's Integer choices (:data:`CHOICES_TOOL`) and FMI Enumerations."""
    out: Dict[str, Dict[str, int]] = {}
    types = {t.get("name"): {i.get("name"): int(i.get("value")) for i in t.iterfind("Enumeration/Item")}
             for t in xml_root.iterfind("TypeDefinitions/SimpleType")}
    for sv in xml_root.iterfind("ModelVariables/ScalarVariable"):
        enum = sv.find("Enumeration")
        if enum is not None and types.get(enum.get("declaredType")):
            out[sv.get("name")] = types[enum.get("declaredType")]
    for tool in xml_root.iterfind("VendorAnnotations/Tool"):
        if tool.get("name") == CHOICES_TOOL:
            for choice in tool.iterfind("Choices/Choice"):
                out[choice.get("variable")] = {i.get("name"): int(i.get("value")) for i in choice.iterfind("Item")}
    return out


# A discrete-time FMU's step: its sample time within this relative rounding, or (what a master
# that accumulates t += dt leaves at the end of a run) a step shorter than SHORT_STEP seconds,
# which is a no-op.
STEP_RTOL = 1e-9
SHORT_STEP = 1e-9
# Output blocks kept per communication point (distinct sets of input values; the oldest goes).
OUTPUTS_KEPT = 8


def _to_integer(x: float) -> int:
    # -1: an Integer output that cannot be computed (its Real neighbours read NaN)
    return int(x) if math.isfinite(x) else -1


def _to_boolean(x: float) -> bool:
    return bool(x >= 0.5)     # NaN (cannot be computed) reads false


# FMI type of a port's element -> (pythonfmu variable class, the model's float to the FMI value)
_FMI_CLASS = {"Real": (Real, float), "Integer": (Integer, _to_integer), "Boolean": (Boolean, _to_boolean)}


def _all_finite(x: np.ndarray) -> bool:
    return bool(np.logical_and.reduce(np.isfinite(x), axis=None))


# Every live instance in this process (weakly): the package's shared caches are released when
# the last one goes (components.fmi.teardown).
_LIVE: "weakref.WeakSet" = weakref.WeakSet()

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
    "m2/Hz": {"m": 2, "s": 1},
    "m2/s2": {"m": 2, "s": -2},
    "m2/s4": {"m": 2, "s": -4},
    "rad2": {"rad": 2},
    "rad2/s2": {"rad": 2, "s": -2},
    "m2/s": {"m": 2, "s": -1},
    "m2/s3": {"m": 2, "s": -3},
    "rad2/s": {"rad": 2, "s": -1},
    "rad2/s3": {"rad": 2, "s": -3},
    "N2": {"kg": 2, "m": 2, "s": -4},
    "W": {"kg": 1, "m": 2, "s": -3},
    "N.s/m": {"kg": 1, "s": -1},
    "N.s": {"kg": 1, "m": 1, "s": -1},
    "N.s/rad": {"kg": 1, "m": 1, "s": -1, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
}


@dataclass(frozen=True)
class Param:
    """An FMU parameter: a scalar, or a vector whose elements are named ``name.label``.

    A choice (one of a few named values) gives ``choices``, the item names, in one tuple
    constant of its model module: ``Param("solver", "ipopt", description=..., choices=SOLVERS)``.
    Its FMI variable is an Integer, item k having the value k + 1, so a tool that drops String
    parameters still carries it; the items are listed in its description and, machine-readable,
    in the model description's ``VendorAnnotations`` (:data:`CHOICES_TOOL`), and a value that is
    no item is refused. Not an FMI Enumeration: libcosim ignores Enumeration variables (with a
    warning), which would drop the choice as OMSimulator drops Strings. ``build`` receives the
    item's name, as for a ``kind=str`` parameter; a scenario gives the name (``"W2"``), an SSP
    archive the value.
    """

    name: str
    start: Any
    unit: Any = "1"  # one unit, or one per element of a vector parameter
    description: str = ""
    labels: Sequence[str] = ()
    kind: type = float  # float, int, bool or str (a choice: str)
    choices: Sequence[str] = ()
    maximum: Optional[float] = None  # the upper bound (components/limits.py): the model description's max

    def __post_init__(self):
        if self.choices:
            object.__setattr__(self, "kind", str)
            object.__setattr__(self, "choices", tuple(self.choices))
            bad = [s for s in self.starts() if s not in self.choices]
            if bad or len(set(self.choices)) != len(self.choices):
                raise ValueError(f"parameter {self.name}: start {self.start!r} must be one of the "
                                 f"distinct items {self.choices}")

    def fmi_type(self) -> str:
        """The FMI 2.0 type of the parameter's variables."""
        if self.choices:
            return "Integer"
        return {float: "Real", int: "Integer", bool: "Boolean", str: "String"}[self.kind]

    def fmi_description(self) -> str:
        """The description, with a choice's items and their values."""
        if not self.choices:
            return self.description
        items = ", ".join(f"{k + 1} {n}" for k, n in enumerate(self.choices))
        return f"{self.description} (Integer: {items})"

    def item_value(self, name: str) -> int:
        """The Enumeration value of a choice's item name."""
        return self.choices.index(name) + 1

    def item_name(self, x: Any) -> str:
        """The item a choice's value (an int) or name stands for; ValueError naming the items."""
        if isinstance(x, str):
            if x in self.choices:
                return x
        elif not isinstance(x, bool) and isinstance(x, (int, np.integer)) and 1 <= int(x) <= len(self.choices):
            return self.choices[int(x) - 1]
        items = ", ".join(f"{k + 1} ({n})" for k, n in enumerate(self.choices))
        raise ValueError(f"{x!r} is not an item of {self.name}: {items}")

    def fmi_names(self) -> List[str]:
        return [f"{self.name}.{lab}" for lab in self.labels] if self.labels else [self.name]

    def starts(self) -> List[Any]:
        if self.labels:
            if len(self.start) != len(self.labels):
                raise ValueError(f"parameter {self.name}: {len(self.labels)} labels, start {self.start!r}")
            return list(self.start)
        return [self.start]


# The FMI types a port's element can have. The model sees every element as a float (a flag
# 1.0 or 0.0, a code 3.0), so its arithmetic does not depend on the type; the adapter converts
# at the FMI boundary.
PORT_TYPES = ("Real", "Integer", "Boolean")


@dataclass(frozen=True)
class Port:
    """A model port (1-D float array) and the FMI scalars its elements map to.

    ``names`` are the FMI variable names of the elements (default ``port.label``); ``units``
    is one unit for all elements or one per element; ``depends_on`` (outputs only) lists the
    input ports the output reads at the same instant (direct feedthrough); ``types`` is one
    FMI type (:data:`PORT_TYPES`) for all elements or one per element: a flag is a
    ``"Boolean"`` (the model sees 1.0 or 0.0), a count or code an ``"Integer"``, so that a
    master carries them as what they are. An Integer or Boolean output that cannot be
    computed (a Real one reads NaN) reads -1 or false.
    """

    name: str
    labels: Sequence[str]
    units: Any = "1"
    description: str = ""
    start: Any = 0.0
    depends_on: Sequence[str] = ()
    names: Optional[Sequence[str]] = None
    types: Any = "Real"

    def __post_init__(self):
        types = self.type_list()
        bad = [t for t in types if t not in PORT_TYPES]
        if bad or len(types) != self.size():
            raise ValueError(f"port {self.name}: types must be one or {self.size()} of {PORT_TYPES}, "
                             f"got {self.types!r}")
        for t, x in zip(types, self.start_list()):
            if t == "Boolean" and x not in (0.0, 1.0) or t == "Integer" and x != int(x):
                raise ValueError(f"port {self.name}: start {x!r} is not a {t}")

    def type_list(self) -> List[str]:
        n = self.size()
        return [self.types] * n if isinstance(self.types, str) else list(self.types)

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
                 depends_on: Sequence[str] = (), start: Any = 0.0) -> Port:
    """A port holding a horizon of ``n_steps + 1`` rows of ``labels``, flattened row-major,
    exchanged as ``fmi_base[k].label`` for k = 0..n_steps; ``start`` is one value, or one
    row repeated over the horizon."""
    names = [f"{fmi_base}[{k}].{lab}" for k in range(n_steps + 1) for lab in labels]
    unit = units if isinstance(units, str) else list(units) * (n_steps + 1)
    if np.ndim(start) != 0:
        start = tuple(start) * (n_steps + 1)
    return Port(name, labels, unit, description, start, depends_on, names)


def _describe(exc: BaseException) -> str:
    """An exception as a message: its text, else its type (never an empty message)."""
    text = str(exc)
    return text if text.strip() else f"{type(exc).__name__} (raised without a message)"


class ComponentSlave(Fmi2Slave):
    """Generic pythonfmu slave around one :class:`Component`.

    Subclasses set ``PARAMETERS``, ``INPUTS``, ``OUTPUTS``, ``description`` and implement
    ``build(params) -> Component`` (a staticmethod mapping parameter values to the model).
    Parameter values reach ``build`` as a dict name -> scalar, or -> numpy array for vector
    parameters. ``FIXED_STEP`` names the parameter that fixes the communication step (a
    discrete-time model), or is None for a model that takes any step; ``DEFAULT_STOP`` is the
    DefaultExperiment's stop time.

    Errors and status codes. pythonfmu 0.7.0 turns any Python exception into fmi2Fatal and
    releases the instance's Python objects (a further call then crashes), and it offers
    exactly one other failure status: ``do_step`` returning False is fmi2Discard, after which
    the instance keeps working. So no FMI call of this class raises. A bad value is logged at
    error level (naming the variable, the value and the time) and the next ``fmi2DoStep`` is
    refused with Discard:

    * a non-finite input is stored (it reads back as set); outputs that would be computed from
      it read NaN; the step is refused until the input is finite again (or a saved state is
      restored with ``fmi2SetFMUstate``);
    * invalid parameters: the model is not built, outputs read NaN, every step is refused;
    * a fixed parameter set after ``fmi2ExitInitializationMode``, a value of the wrong type or
      one beyond the parameter's ``maximum``: the value is ignored (it reads back unchanged),
      an error is logged and the next step is refused (once);
    * a step size other than ``FIXED_STEP``'s value (within :data:`STEP_RTOL`; a step shorter
      than :data:`SHORT_STEP` is a no-op, outputs held), or a communication point that is not
      where the last step ended (a time jump): the step is refused;
    * a model failure while stepping or computing outputs: the step is refused, or the
      outputs read NaN.
    """

    PARAMETERS: ClassVar[Sequence[Param]] = ()
    INPUTS: ClassVar[Sequence[Port]] = ()
    OUTPUTS: ClassVar[Sequence[Port]] = ()
    FIXED_STEP: ClassVar[Optional[str]] = None
    DEFAULT_STOP: ClassVar[float] = 10.0
    author = "wave-preview-nmpc contributors"
    license = "MIT"
    version = __version__     # the model description's version: the package's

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
        self._mode = "instantiated"      # -> "initialization" -> "step" -> "terminated"
        self._params: Dict[str, List[Any]] = {p.name: p.starts() for p in self.PARAMETERS}
        # All inputs in one array and all outputs in another, each port a view of its block:
        # a master's fmi2SetReal/fmi2GetReal of a whole block is then one slice (_plan).
        self._input_block, self._inputs, self._offsets = self._blocks(self.INPUTS)
        self._output_block, self._outputs, out_offsets = self._blocks(self.OUTPUTS)
        self._offsets.update(out_offsets)
        self._dirty = True
        # The output blocks computed since the time, the state or the parameters last changed,
        # per input block: a master that sets inputs it has read the outputs with before (an
        # iterating one) gets them again without the model computing them again.
        self._outputs_by_inputs: Dict[bytes, np.ndarray] = {}
        # False only while every input is known to be finite: a non-finite value can arrive
        # only through _set_input or a restored state, which set it (so that the per-step
        # checks of _refusal and _refresh_outputs scan the inputs only then).
        self._maybe_nonfinite = True
        self._output_arrays = [(port.name, self._outputs[port.name], frozenset(port.depends_on))
                               for port in self.OUTPUTS]
        self._model_key: Optional[tuple] = None      # the parameter values the model was built from
        self._build_error: Optional[tuple] = None    # (parameter values, message) of a failed build
        self._state_error: Optional[str] = None      # a failed fmi2SetFMUstate
        self._refused_value: Optional[str] = None    # a parameter value ignored: the next step is refused
        self._meta: Dict[str, tuple] = {}  # FMI name -> (unit, dependency port names)
        self._maxima: Dict[str, float] = {}  # FMI name of a bounded parameter -> its maximum
        # Value reference -> (container, index, kind, name) of every Real, for the vectorised
        # get_real/set_real below; kind is "param", "input" or "output".
        self._reals: Dict[int, tuple] = {}
        self._get_plans: Dict[tuple, tuple] = {}
        self._set_plans: Dict[tuple, tuple] = {}
        # The variables' getters and setters reach the instance through a weak reference: no
        # reference cycle, so the instance (and the CasADi objects of its model) is released
        # as soon as fmi2FreeInstance drops it, not at some later garbage collection.
        me = weakref.ref(self)
        for p in self.PARAMETERS:
            self._register_param(p, me)
        for port in self.INPUTS:
            self._register_port(port, Fmi2Causality.input, me)
        for port in self.OUTPUTS:
            self._register_port(port, Fmi2Causality.output, me)
        self.default_experiment = DefaultExperiment(0.0, self.DEFAULT_STOP, self._default_step())
        _LIVE.add(self)
        # The model's imports (CasADi) are loaded by now: a host that instantiates and exits
        # without initialising gets the clean exit path too (components/fmi/teardown.py).
        teardown.protect_exit()

    @staticmethod
    def _blocks(ports):
        """(block, {port: view of its elements}, {port: offset in the block})."""
        block = np.array([v for p in ports for v in p.start_list()], dtype=float)
        views, offsets, o = {}, {}, 0
        for p in ports:
            views[p.name], offsets[p.name] = block[o:o + p.size()], o
            o += p.size()
        return block, views, offsets

    @classmethod
    def _default_step(cls) -> float:
        if cls.FIXED_STEP is None:
            return 0.1
        return float(next(p.start for p in cls.PARAMETERS if p.name == cls.FIXED_STEP))

    def _register_param(self, p: Param, me) -> None:
        cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}[p.fmi_type()]
        values = self._params[p.name]
        for i, name in enumerate(p.fmi_names()):
            if p.choices:     # an Integer to pythonfmu, the item's name to the model
                def getter(v=values, i=i):
                    return p.item_value(v[i])

                def setter(x, i=i, name=name):
                    me()._set_param(name, values, i, p.item_name, x)
            else:
                def getter(v=values, i=i):
                    return v[i]

                def setter(x, i=i, name=name, kind=p.kind):
                    me()._set_param(name, values, i, kind, x)
            var = cls(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                      initial=Fmi2Initial.exact, description=p.fmi_description(), getter=getter, setter=setter)
            self.register_variable(var, nested=False)
            if p.kind is float:
                self._reals[var.value_reference] = (values, i, "param", name)
            if p.maximum is not None:
                self._maxima[name] = p.maximum
            unit = p.unit if isinstance(p.unit, str) else p.unit[i]
            self._meta[name] = (unit if p.kind is float else None, None)

    def _register_port(self, port: Port, causality: Fmi2Causality, me) -> None:
        units = port.unit_list()
        for i, (name, kind) in enumerate(zip(port.fmi_names(), port.type_list())):
            cls, to_fmi = _FMI_CLASS[kind]
            # FMI 2.0: an Integer or Boolean cannot be continuous (pythonfmu's default)
            variability = {} if kind == "Real" else {"variability": Fmi2Variability.discrete}
            if causality == Fmi2Causality.input:
                arr = self._inputs[port.name]
                entry = (self._input_block, self._offsets[port.name] + i, "input", name)

                def getter(a=arr, i=i, to_fmi=to_fmi):
                    return to_fmi(a[i])

                if kind == "Real":
                    def setter(x, entry=entry):
                        me()._set_input(entry, x)
                else:   # stored as the float the model reads (true: 1.0)
                    def setter(x, entry=entry, kind={"Integer": int, "Boolean": bool}[kind]):
                        me()._set_input(entry, float(kind(x)))
                var = cls(name, causality=causality, description=port.description,
                          getter=getter, setter=setter, **variability)
                var.start = to_fmi(arr[i])
                deps = None
            else:
                def getter(port_name=port.name, i=i, to_fmi=to_fmi):
                    return to_fmi(me()._output_value(port_name, i))
                var = cls(name, causality=causality, description=port.description,
                          initial=Fmi2Initial.calculated, getter=getter, **variability)
                deps = tuple(port.depends_on)
            self.register_variable(var, nested=False)
            var.setter = None if causality == Fmi2Causality.output else var.setter
            # Integer and Boolean variables carry no unit (FMI 2.0 has none for them)
            self._meta[name] = (units[i] if kind == "Real" else None, deps)
            if kind != "Real":
                continue
            if causality == Fmi2Causality.input:
                self._reals[var.value_reference] = entry
            else:
                self._reals[var.value_reference] = (self._output_block, self._offsets[port.name] + i,
                                                    "output", name)

    # fmi2Get/SetInteger and fmi2Get/SetBoolean: pythonfmu's, which raise (fmi2Fatal) on a
    # value reference of another type or a getter that fails; here the error is logged and
    # the call answers (zeros), as fmi2GetReal does.
    def get_integer(self, vrs):
        return self._get_typed(vrs, Integer, int, 0)

    def get_boolean(self, vrs):
        return self._get_typed(vrs, Boolean, bool, False)

    def set_integer(self, vrs, values):
        self._set_typed(vrs, values, Integer)

    def set_boolean(self, vrs, values):
        self._set_typed(vrs, values, Boolean)

    def _get_typed(self, vrs, cls, kind, default):
        try:
            out = []
            for vr in vrs:
                var = self.vars.get(vr)
                if not isinstance(var, cls):
                    raise LookupError(f"no {cls.__name__} variable has value reference {vr}")
                out.append(kind(var.getter()))
            return out
        except Exception as exc:
            self._error(f"fmi2Get{cls.__name__} failed: {_describe(exc)}")
            return [default] * len(vrs)

    def _set_typed(self, vrs, values, cls):
        for vr, x in zip(vrs, values):
            var = self.vars.get(vr)
            if not isinstance(var, cls) or var.setter is None:
                self._error(f"fmi2Set{cls.__name__}: value reference {vr} is not a settable {cls.__name__} "
                            f"(value ignored)")
                continue
            try:
                var.setter(x)
            except Exception as exc:
                self._error(f"fmi2Set{cls.__name__} of {var.name} failed: {_describe(exc)}")

    # ------------------------------------------------------------------ the model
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
                    x = overrides.pop(name)
                    v[i] = p.item_name(x) if p.choices else p.kind(x)
            values[p.name] = np.array(v, dtype=float) if p.labels and p.kind is float else (list(v) if p.labels else v[0])
        if overrides:
            raise ValueError(f"{cls.__name__} has no parameter(s) {sorted(overrides)}")
        return values

    @classmethod
    def make_model(cls, overrides: Optional[Dict[str, Any]] = None) -> Component:
        """The model this FMU wraps, built in-process from the same parameters."""
        return cls.build(cls.parameter_values(overrides))

    def _param_key(self) -> tuple:
        return tuple(tuple(v) for v in self._params.values())

    def _ensure_model(self) -> bool:
        """The model for the current parameter values, built once per change of them (so that
        outputs are right from Initialization Mode on); False when they are invalid."""
        key = self._param_key()
        if self.model is not None and key == self._model_key:
            return True
        if self._build_error is not None and self._build_error[0] == key:
            return False
        current = {name: v[i] for p in self.PARAMETERS for v in [self._params[p.name]]
                   for i, name in enumerate(p.fmi_names())}
        caught: List[warnings.WarningMessage] = []
        self.model, self._model_key, self._build_error = None, None, None
        try:
            # A model warns while it builds of a documented fallback (RuntimeWarning): the
            # master sees it as an FMI warning. Other warnings go on to Python's handling.
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", RuntimeWarning)
                model = self.make_model(current)
        except Exception as exc:
            self._forward_warnings(caught)
            message = f"invalid parameters: {_describe(exc)}"
            self._build_error = (key, message)
            self._error(message)
            return False
        self._forward_warnings(caught)
        self.model, self._model_key = model, key
        self._stale()
        return True

    def _forward_warnings(self, caught) -> None:
        for w in caught:
            if issubclass(w.category, RuntimeWarning):
                self.log(f"{self.instance_name}: {w.message}", Fmi2Status.warning)
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)

    # ------------------------------------------------------------------ FMI calls
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._time = float(start_time)

    def enter_initialization_mode(self):
        self._mode = "initialization"

    def exit_initialization_mode(self):
        try:
            self._ensure_model()
        except Exception as exc:   # pragma: no cover - _ensure_model catches the model's errors
            self._error(f"initialisation failed: {_describe(exc)}")
        # Outputs computed in Initialization Mode stay valid (same model, inputs and time; a
        # rebuilt model marked them stale): no second prediction or solve for the same inputs.
        self._mode = "step"
        teardown.protect_exit()

    def do_step(self, current_time, step_size):
        try:
            t, h = float(current_time), float(step_size)
            refusal = self._refusal(t, h)
            if refusal:
                self._error(f"step from t = {current_time:g} s refused: {refusal}")
                return False
            if self.FIXED_STEP is not None and h < SHORT_STEP:
                # What is left of a run by a master that accumulates t += dt: nothing to
                # sample, the outputs are held.
                self.log(f"{self.instance_name}: step of {h:.3g} s from t = {t:.12g} s (< {SHORT_STEP:g} s, "
                         f"left by rounding of the communication time) taken as a no-op: outputs held")
                self._time = t + h
                return True
            # A discrete-time model steps with its own sample time, the master's clock is kept.
            self.model.advance(t, float(self._params[self.FIXED_STEP][0]) if self.FIXED_STEP else h,
                               self._inputs)
        except Exception as exc:
            self._error(f"step from t = {current_time:g} s failed: {_describe(exc)}")
            return False
        self._time = float(current_time) + float(step_size)
        self._stale()
        return True

    def _refusal(self, t: float, h: float) -> str:
        """Why a step from t over h cannot be taken ('' when it can)."""
        if self._mode != "step":
            return f"the FMU is in {self._mode} mode (a step needs fmi2ExitInitializationMode first)"
        if self._state_error:
            return self._state_error
        if self._refused_value:
            refused, self._refused_value = self._refused_value, None
            return refused
        if self.model is None:
            return self._build_error[1] if self._build_error else "the model is not built"
        if self._maybe_nonfinite:
            for name, arr in self._inputs.items():
                if not np.isfinite(arr).all():
                    port = next(p for p in self.INPUTS if p.name == name)
                    bad = port.fmi_names()[int(np.flatnonzero(~np.isfinite(arr))[0])]
                    return f"input {bad} is {arr[port.fmi_names().index(bad)]!r}"
            self._maybe_nonfinite = False
        if not abs(t - self._time) <= 1e-9 * max(1.0, abs(t)):
            return (f"time jump: the last step ended at t = {self._time:.12g} s, this one starts at "
                    f"{t:.12g} s (steps must be contiguous)")
        if self.FIXED_STEP is not None:
            dt = float(self._params[self.FIXED_STEP][0])
            if not (abs(h - dt) <= STEP_RTOL * dt or 0.0 < h < SHORT_STEP):
                return (f"step size {h:.12g} s: this discrete-time FMU steps only with its sample time "
                        f"{self.FIXED_STEP} = {dt:g} s (within {STEP_RTOL:g} relative; a step shorter than "
                        f"{SHORT_STEP:g} s is a no-op) (canHandleVariableCommunicationStepSize=false)")
        if not h > 0.0:
            return f"step size {h!r} s must be > 0"
        return ""

    def terminate(self):
        self._refresh_outputs()    # the final outputs stay readable after terminate
        self._mode = "terminated"
        self._release()
        teardown.protect_exit()

    def _release(self) -> None:
        """Drop the model (its CasADi objects); the package's caches go with the last instance."""
        self.model = None
        _LIVE.discard(self)
        if not _LIVE:
            teardown.release()

    def __del__(self):
        try:
            self._release()
        except Exception:   # during interpreter shutdown modules may already be gone
            pass

    def _stale(self) -> None:
        """The time, the state or the parameters changed: every output computed is stale."""
        self._dirty = True
        self._outputs_by_inputs.clear()

    def _refresh_outputs(self) -> None:
        """Outputs at the current time from the current inputs (once per communication point
        and set of input values, :attr:`_outputs_by_inputs`).

        In Initialization Mode the model is built from the parameters set so far, so a master
        reads the true initial outputs. NaN when they cannot be computed (see the class
        docstring)."""
        if not self._dirty or self._mode == "terminated":
            return
        built = self._mode == "step" or self._ensure_model()
        self._dirty = False      # after a build, which marks the outputs stale
        if not built:
            self._set_outputs_nan()
            return
        if self.model is None:
            self._set_outputs_nan()
            return
        key = self._input_block.tobytes()
        kept = self._outputs_by_inputs.get(key)
        if kept is not None:
            self._output_block[:] = kept
            return
        inputs, bad = self._inputs, ()
        if self._maybe_nonfinite:
            bad = frozenset(n for n, a in self._inputs.items() if not np.isfinite(a).all())
        if bad:   # the outputs that depend on a non-finite input read NaN, the others stay right
            inputs = dict(inputs)
            for port in self.INPUTS:
                if port.name in bad:
                    inputs[port.name] = np.array(port.start_list(), dtype=float)
        try:
            out = self.model.output(self._time, inputs)
            for name, arr, depends_on in self._output_arrays:
                arr[:] = np.nan if bad and depends_on & bad else out[name]
            if not bad:
                if len(self._outputs_by_inputs) >= OUTPUTS_KEPT:
                    del self._outputs_by_inputs[next(iter(self._outputs_by_inputs))]   # the oldest
                self._outputs_by_inputs[key] = self._output_block.copy()
        except Exception as exc:
            self._error(f"output at t = {self._time:g} s failed: {_describe(exc)}")
            self._set_outputs_nan()

    def _set_outputs_nan(self) -> None:
        for arr in self._outputs.values():
            arr[:] = np.nan

    def _output_value(self, port_name: str, i: int) -> float:
        self._refresh_outputs()
        return float(self._outputs[port_name][i])

    # Vectorised fmi2GetReal/fmi2SetReal: one table look-up per value instead of pythonfmu's
    # per-variable getter and type checks (the master exchanges whole blocks each step).
    def get_real(self, vrs):
        try:
            key = tuple(vrs)
            plan = self._get_plans.get(key)
            if plan is None:
                plan = self._get_plans[key] = self._plan(key)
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
        except Exception as exc:
            self._error(f"fmi2GetReal failed: {_describe(exc)}")
            return [math.nan] * len(vrs)

    def _plan(self, vrs):
        """Contiguous runs (container, start, stop) covering ``vrs`` in order."""
        runs = []
        reads_outputs = False
        for vr in vrs:
            entry = self._reals.get(vr)
            if entry is None:
                raise KeyError(f"no Real variable has value reference {vr}")
            c, i, kind, _ = entry
            reads_outputs |= kind == "output"
            if runs and runs[-1][0] is c and runs[-1][2] == i:
                runs[-1][2] = i + 1
            else:
                runs.append([c, i, i + 1])
        return [tuple(r) for r in runs], reads_outputs

    def set_real(self, vrs, values):
        try:
            if len(vrs) == 1:      # scalar masters (libcosim, most C hosts) set one at a time
                entry = self._reals.get(vrs[0])
                if entry is not None and entry[2] == "input":
                    return self._set_input(entry, values[0])
            key = tuple(vrs)
            plan = self._set_plans.get(key)
            if plan is None:
                plan = self._set_plans[key] = self._input_plan(key)
            if not plan:                       # parameters, or not settable: value by value
                return self._set_real_each(vrs, values)
            values = list(values)
            o = 0
            for c, a, b in plan:
                v = values[o:o + b - a]
                o += b - a
                # Re-sent inputs keep the outputs (_set_input). Python floats compared as a
                # list: a NaN is never equal to a fresh float, so it reaches the check below.
                if c[a:b].tolist() == v:
                    continue
                x = np.array(v, dtype=float)
                if not _all_finite(x):
                    self._set_real_each(vrs, values)   # names each bad value
                    return
                c[a:b] = x
                self._dirty = True
        except Exception as exc:
            self._error(f"fmi2SetReal failed: {_describe(exc)}")

    def _input_plan(self, vrs):
        """Contiguous runs (array, start, stop) when every vr is an input, else ()."""
        if any(self._reals.get(vr, (None, 0, "none"))[2] != "input" for vr in vrs):
            return ()
        return self._plan(vrs)[0]

    def _set_real_each(self, vrs, values):
        for vr, x in zip(vrs, values):
            entry = self._reals.get(vr)
            if entry is None or entry[2] == "output":
                self._error(f"fmi2SetReal: value reference {vr} is not a settable Real (value ignored)")
            elif entry[2] == "input":
                self._set_input(entry, x)
            else:
                c, i, _, name = entry
                self._set_param(name, c, i, float, x)

    def _set_input(self, entry, x) -> None:
        c, i, _, name = entry
        # Outputs are a function of the inputs: setting the same value again (a master re-sends
        # every input before the step) keeps the computed outputs. A NaN is never equal.
        if c[i] == x:
            return
        x = float(x)
        if not math.isfinite(x):
            self._maybe_nonfinite = True
            self._error(f"input {name} received the non-finite value {x!r} at t = {self._time:g} s; "
                        f"the next step is refused until it is finite")
        c[i] = x
        self._dirty = True

    def _set_param(self, name: str, values: list, i: int, kind: Callable, x) -> None:
        try:
            x = kind(x)
        except (TypeError, ValueError) as exc:
            self._refuse(f"parameter {name}: cannot take {x!r} ({exc}); value ignored")
            return
        if values[i] == x:
            return
        if name in self._maxima and x > self._maxima[name]:
            self._refuse(f"parameter {name} = {x!r} exceeds its maximum {self._maxima[name]!r} (the model "
                         f"description's max); value ignored")
            return
        if self._mode in ("step", "terminated"):
            self._refuse(f"parameter {name} is fixed: it cannot change after initialisation "
                         f"(kept {values[i]!r}, ignored {x!r})")
            return
        values[i] = x
        self._stale()

    def _refuse(self, msg: str) -> None:
        """A value that was ignored: logged, and the next step is refused (Discard) saying so."""
        self._error(msg)
        self._refused_value = msg

    def _error(self, msg: str) -> None:
        """Log at error level, with the traceback (if any) at logAll, and carry on."""
        self.log(f"{self.instance_name}: {msg}", Fmi2Status.error)
        detail = traceback.format_exc()
        if detail and not detail.startswith("NoneType"):
            self.log(detail, Fmi2Status.error, category="logAll")

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> Dict[str, Any]:
        return {
            "time": self._time,
            "mode": self._mode,
            "params": {k: list(v) for k, v in self._params.items()},
            "inputs": {k: v.tolist() for k, v in self._inputs.items()},
            "model": self.model.get_state() if self.model is not None else None,
        }

    def _set_fmu_state(self, state: Dict[str, Any]):
        try:
            self._time = float(state["time"])
            for k, v in state["params"].items():
                self._params[k][:] = v
            for k, v in state["inputs"].items():
                self._inputs[k][:] = v
            self._maybe_nonfinite = True
            self._mode = state.get("mode", "step")
            if state["model"] is not None:
                if not self._ensure_model():
                    raise ValueError("the saved parameters do not build a model")
                self.model.set_state(state["model"])
            self._state_error = None
        except Exception as exc:
            self._state_error = f"fmi2SetFMUstate failed: {_describe(exc)}"
            self._error(self._state_error)
        self._stale()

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
        # UnitDefinitions and TypeDefinitions precede LogCategories/ModelVariables in the FMI 2.0
        # schema.
        children = list(root)
        insert_at = next(i for i, c in enumerate(children) if c.tag in ("LogCategories", "DefaultExperiment", "ModelVariables"))
        root.insert(insert_at, unit_defs)
        choices = [(name, p) for p in self.PARAMETERS if p.choices for name in p.fmi_names()]
        if choices:   # VendorAnnotations stands just before ModelVariables
            vendor = Element("VendorAnnotations")
            # one element in a Tool (the FMI 2.0 schema's xs:any has maxOccurs 1)
            tool = SubElement(SubElement(vendor, "Tool", {"name": CHOICES_TOOL}), "Choices")
            for name, p in choices:
                choice = SubElement(tool, "Choice", {"variable": name})
                for item in p.choices:
                    SubElement(choice, "Item", {"name": item, "value": str(p.item_value(item))})
            root.insert(list(root).index(root.find("ModelVariables")), vendor)

        index = {}
        port_of = {}
        by_name = {v.name: v for v in self.vars.values()}
        for i, sv in enumerate(root.find("ModelVariables")):
            name = sv.get("name")
            index[name] = i + 1
            unit, _ = self._meta[name]
            if unit is not None:
                sv[0].set("unit", unit)
            if name in self._maxima:
                bound = self._maxima[name]
                sv[0].set("max", str(int(bound)) if sv[0].tag == "Integer" else repr(float(bound)))
            if sv[0].tag == "Real" and sv[0].get("start") is not None:
                # pythonfmu writes 16 significant digits, which do not always give the double
                # back (0.1**2 is written 0.01): a master applying the start values would move
                # the FMU off its own defaults. Then repr, the shortest exact form.
                value = float(by_name[name].start)
                if not float(sv[0].get("start")) == value and not math.isnan(value):
                    sv[0].set("start", repr(value))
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
            # Outputs are initial="calculated": a master may read them in Initialization Mode,
            # where they depend on the inputs they read at every step and on the parameters
            # (the model is built from them). Listed, because no dependencies attribute means
            # "on every known", which makes a master see algebraic loops where there are none.
            params = " ".join(str(index[n]) for p in self.PARAMETERS for n in p.fmi_names())
            initial = SubElement(root.find("ModelStructure"), "InitialUnknowns")
            for unknown_el in outputs:
                deps = " ".join(filter(None, [unknown_el.get("dependencies"), params]))
                known = sorted(map(int, deps.split()))
                SubElement(initial, "Unknown", {"index": unknown_el.get("index"),
                                                "dependencies": " ".join(map(str, known)),
                                                "dependenciesKind": " ".join(["dependent"] * len(known))})
        root.find("CoSimulation").set("canHandleVariableCommunicationStepSize",
                                      "false" if self.FIXED_STEP is not None else "true")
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
# d tau_E / d nu, row-major: rows [X, Z, M], columns [u, w, q].
LOAD_JACOBIAN_LABELS = tuple(f"d{load}_d{v}" for load in LOAD_LABELS for v in VELOCITY_LABELS)
LOAD_JACOBIAN_UNITS = ("N.s/m", "N.s/m", "N.s/rad", "N.s/m", "N.s/m", "N.s/rad", "N.s", "N.s", "N.m.s/rad")
