"""The fixed-step co-simulation master: instantiate the FMUs with FMPy, initialise them,
step them, report every communication point to the observers.

Time (docs/architecture.md, "Time"): t_k = start + k h from the integer k, k = 0 .. n with
n = round((stop - start) / h). The outputs at t_0 .. t_n (n + 1 samples) go to the
observers; the FMUs make n steps.

Gauss-Seidel (default; docs/architecture.md, "Sampling"), per communication point t_k:

1. for each FMU in the feedthrough order (:func:`orchestrator.system.gauss_seidel_schedule`):
   set its inputs whose sources come earlier in the order (they already hold their t_k
   values), then read its outputs;
2. set every remaining input (a source at or after its FMU in the order: an input without
   feedthrough, e.g. the EKF's mu) from the sources' t_k values;
3. ``do_step(t_k, h)`` on every FMU.

(When FMUs feed each other without an algebraic loop, an FMU is visited twice in step 1:
first for its outputs that can be computed, later for the rest; see the schedule.)

Every input therefore holds its source's t_k value when the FMUs step, with no artificial
delay: the paper's loop (Vehicle -> WaveField -> EKF -> Reference -> Controller, then the
vehicle integrates [t_k, t_k + h] with mu_k and tau_E(t_k) held).

Jacobi (option): per t_k read every output, then set every input from them, then step. The
FMUs are evaluated in parallel fashion, so a feedthrough output read at t_k was computed from
inputs set at t_{k-1}: each feedthrough link of a chain adds one step of lag. On this
project's loop the wave load applied over [t_k, t_k + h] is the one at the pose of t_{k-1},
and mu_k comes from the reference of t_{k-1} and the estimate from the measurement y_{k-2}.
At t_0 there is no t_{-1}: before the first communication point the master reads every
output and sets every input once per FMU, so that the feedthrough outputs at t_0 are
consistent with the connected values (as a Gauss-Seidel pass would give them) instead of
being computed from the inputs' start values. This is what libcosim's fixed-step algorithm
does in its initialisation (as many exchange rounds as there are FMUs), so the two masters
step the same system from the same values.

Values are exchanged with one ``fmi2GetReal``/``fmi2SetReal`` call per FMU per phase (and one
``fmi2GetInteger``/``fmi2SetInteger`` or ``fmi2GetBoolean``/``fmi2SetBoolean`` per FMU and
phase that has Integer or Boolean variables to exchange: a flag, a solver status), through
FMPy's ctypes functions on preallocated buffers: all outputs anybody reads land in one numpy
vector of floats (the observers see it; a Boolean's true is 1.0, so the recorder writes it
as 1, as it wrote a flag held in a Real), and each FMU's input buffer is gathered from it
with one ``numpy.take``.

Errors (docs/architecture.md, "Errors"): a call returning Discard, Error or Fatal stops the run with a
message naming the instance, the FMU, the function, the simulated time and the instance's
log messages; so does an error an FMU logs while its calls return OK (how a pythonfmu FMU
refuses a value without going Fatal, :meth:`_Slave.check_log`). The observers then get
``on_end`` with status "failed", so that what was recorded up to then is written. An instance
that returned Error or Fatal gets no further call but ``fmi2FreeInstance`` (none at all for a
pythonfmu FMU, see :meth:`_Slave.close`); one that discarded a step is terminated and freed.
An observer that cannot record (a full disk) raises :class:`OutputError`: the run fails the
same way, with no instance to blame.

Outcomes: an observer that finds the run has reached an end of the models' validity (the
vehicle above the surface, ``orchestrator.observers.StopAtBreach``) raises :class:`RunEnded`
from ``on_step``. The run stops after that communication point with status "ok" (it is an
outcome of the run, not a failure), ``RunResult.ended`` = {"kind", "time"}; the observers
after it in the list have not seen that point, so such an observer goes last.

Interruption: :meth:`Master.run` installs handlers of SIGINT and SIGTERM (main thread only,
the previous ones restored after the run) that only set a flag; the loop reads it once per
communication point, after the observers have seen t_k. So a signal never interrupts an FMU
inside a call (a KeyboardInterrupt raised in an FMU's Python used to fail that FMU); the run
ends with status "interrupted", ``RunResult.signal`` set and what was recorded written, and
``run`` returns normally (the CLI exits 128 + the signal). docs/reliability.md has the rest.

Timing: ``RunResult.wall`` holds the whole run, the initialisation, the stepping loop (also
in process CPU time), the time inside each instance's FMI calls while stepping ("fmus"; split
by call in "fmu_calls": set_real, get_real, do_step; the Integer and Boolean sets and gets
count with the Real ones), and the rest of the loop ("master": exchange, observers).
"""
from __future__ import annotations

import ctypes
import hashlib
import itertools
import os
import signal
import tempfile
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
# The installed pythonfmu and components, imported before any FMU is loaded: a pythonfmu FMU
# puts its resources folder first on sys.path, and a package first imported from there (the
# FMU's bundled copy) would shadow the installed one for the rest of the process; pythonfmu's
# builder from such a copy builds FMUs without binaries.
import components  # noqa: F401
import pythonfmu  # noqa: F401
from fmpy import calloc, free
from fmpy import platform as fmpy_platform
from fmpy import sharedLibraryExtension as fmpy_extension
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from . import archives, signals
from .system import EXCHANGED, Instance, Schedule, System, Variable, start_number

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_WARNING = 1


class OutputError(RuntimeError):
    """Writing the run's results failed while it ran (a full disk, a file-size limit): an
    observer raises it from ``on_step`` and the run stops with status "failed"."""


class RunEnded(Exception):
    """Raised by an observer's ``on_step``: the run ends here as an outcome (module docstring)."""

    def __init__(self, kind: str, time: float, message: str = ""):
        super().__init__(message or f"{kind} at t = {time:.10g} s")
        self.kind, self.time = kind, float(time)


class FmuCallError(RuntimeError):
    """An FMI call that returned Discard, Error or Fatal (or an FMU that cannot be loaded)."""

    def __init__(self, message: str, instance: str):
        super().__init__(message)
        self.instance = instance


@dataclass(frozen=True)
class LogMessage:
    status: str
    category: Optional[str]
    message: str

    def as_dict(self) -> Dict[str, Any]:
        return {"status": self.status, "category": self.category, "message": self.message}


# One logger for every instance: fmpy.logging's proxy keeps a single Python logger per process,
# so messages are routed to their instance by the componentEnvironment pointer (or, for an
# FMU that does not pass it back, by the instance name).
_LOGBOOKS: Dict[int, List[LogMessage]] = {}
_BY_NAME: Dict[str, List[LogMessage]] = {}
_ENV_IDS = itertools.count(1)


def _decode(b) -> Optional[str]:
    return None if b is None else b.decode("utf-8", errors="replace")


def _log(env, instance_name, status, category, message):
    book = _LOGBOOKS.get(env or 0)
    if book is None:
        book = _BY_NAME.get(_decode(instance_name) or "")
        if book is None:   # not an instance of ours
            return
    label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
    book.append(LogMessage(label, _decode(category), _decode(message) or ""))


_LOGGER = fmi2CallbackLoggerTYPE(_log)
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)


@dataclass
class RunResult:
    """What happened in a run (the observers get it in ``on_end``)."""

    status: str                          # "ok", "failed" or "interrupted"
    message: str = ""
    failed_instance: Optional[str] = None
    steps: int = 0                       # do_step rounds completed
    samples: int = 0                     # communication points reported to the observers
    failed_time: Optional[float] = None
    wall: Dict[str, Any] = field(default_factory=dict)
    logs: Dict[str, List[Dict[str, Any]]] = field(default_factory=dict)
    algorithm: str = "gauss-seidel"
    order: List[str] = field(default_factory=list)
    signal: Optional[int] = None         # the signal that interrupted the run (SIGINT, SIGTERM)
    phase: str = ""                      # where it failed: instantiation, initialisation, stepping
    ended: Optional[Dict[str, Any]] = None   # {"kind", "time", "message"}: stopped as an outcome (RunEnded)


class Layout:
    """Where each variable's value is in the vector the observers receive.

    ``index[full_name]`` for every read output, every connected input (its source's slot)
    and every recorded unconnected input (a constant slot holding its start value)."""

    def __init__(self, system: System, schedule: Schedule):
        self.index: Dict[str, int] = {}
        self.offsets: List[int] = []      # per phase-1 visit: where its outputs start
        pos = 0
        for visit in schedule.visits:
            self.offsets.append(pos)
            # A visit's Reals first, then its Integers, then its Booleans: each type's block is
            # contiguous, so that one fmi2Get<Type> call fills it (_by_type).
            for v in (v for vs in _by_type(visit.outputs).values() for v in vs):
                self.index[v.full] = pos
                pos += 1
        sources = system.source_of()
        for target, src in sources.items():
            self.index[target] = self.index[src.full]
        constants = []
        wanted = list(system.record) + [v for vs in system.roles.values() for v in vs]
        for v in wanted:
            if v.full not in self.index:
                self.index[v.full] = pos + len(constants)
                constants.append(start_number(v))
        self.size = pos + len(constants)
        self.constants = np.array(constants)
        self.constant_start = pos

    def indices(self, variables: Sequence[Variable]) -> np.ndarray:
        return np.array([self.index[v.full] for v in variables], dtype=np.intp)


def _by_type(variables: Sequence[Variable]) -> Dict[str, List[Variable]]:
    """The variables by FMI type (Real, Integer, Boolean; those present), in order within each."""
    out: Dict[str, List[Variable]] = {t: [] for t in EXCHANGED}
    for v in variables:
        out[v.type].append(v)
    return {t: vs for t, vs in out.items() if vs}


class Observer:
    """Sees the run: ``on_start`` once before t_0, ``on_step`` at each communication point
    (``values`` is the master's live vector: copy what you keep), ``on_end`` once."""

    def on_start(self, system: System, layout: Layout) -> None:
        pass

    def on_step(self, k: int, t: float, values: np.ndarray) -> None:
        pass

    def on_end(self, result: RunResult) -> None:
        pass


_UNZIPPED: Dict[tuple, str] = {}
_UNZIP_ROOT: Optional[tempfile.TemporaryDirectory] = None
_LIBRARIES: Dict[str, str] = {}   # content hash -> the first path it was loaded from


_UNZIP_PREFIX = "wave_nmpc_fmus_"


def remove_stale_extractions() -> List[str]:
    """Remove the extraction folders of processes of this user that no longer exist (a run
    killed with SIGKILL cannot remove its own); return their paths."""
    import shutil

    removed = []
    root = tempfile.gettempdir()
    try:
        entries = os.listdir(root)
    except OSError:
        return removed
    for entry in entries:
        if not entry.startswith(_UNZIP_PREFIX):
            continue
        pid = entry[len(_UNZIP_PREFIX):].split("_", 1)[0]
        path = os.path.join(root, entry)
        try:
            if not pid.isdigit() or os.stat(path).st_uid != os.getuid():
                continue
            os.kill(int(pid), 0)
            continue                      # alive (or another process now has the pid)
        except ProcessLookupError:
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
        except OSError:
            continue
    return removed


def unzipped(path) -> str:
    """The folder an FMU file is extracted to: once per file and content per process (its
    shared library stays loaded, see :meth:`_Slave.close`), removed at exit. Extracted within
    the limits of :mod:`orchestrator.archives` (an :class:`~orchestrator.archives.ArchiveError`
    says what to change)."""
    global _UNZIP_ROOT
    st = os.stat(path)
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key not in _UNZIPPED:
        if _UNZIP_ROOT is None:
            remove_stale_extractions()
            try:
                _UNZIP_ROOT = tempfile.TemporaryDirectory(prefix=f"{_UNZIP_PREFIX}{os.getpid()}_")
            except OSError as exc:
                raise archives.ArchiveError(f"cannot create the FMUs' extraction folder in "
                                            f"{tempfile.gettempdir()}: {exc.strerror or exc}; set TMPDIR to a "
                                            f"folder that can take it") from None
            signals.at_abort(_UNZIP_ROOT.cleanup)     # the watchdog's exit skips the interpreter's
        folder = os.path.join(_UNZIP_ROOT.name, str(len(_UNZIPPED)))
        _UNZIPPED[key] = str(archives.extract(path, folder, str(path), "FMU"))
    return _UNZIPPED[key]


def _resource_uri_refused(unzip_dir: str, model_identifier: str) -> Optional[str]:
    """Why a pythonfmu FMU without this project's resource-URI fix (components/fmi/
    resource_uri.c) would crash in fmi2Instantiate from ``unzip_dir``: pythonfmu 0.7 decodes
    only "%20" of the URI, so a path that needs other escapes (a non-ASCII character) leads
    it to a folder that does not exist. None when it can start."""
    if os.path.isfile(os.path.join(unzip_dir, "binaries", fmpy_platform, "libpythonfmu-export.so")):
        return None
    from pathlib import Path
    import re

    uri = Path(unzip_dir, "resources").as_uri()
    if not re.search(r"%(?!20)[0-9A-Fa-f]{2}", uri):
        return None
    return (f"it is a pythonfmu 0.7 FMU, which cannot start from a path that needs percent-encoding in its "
            f"resource URI ({uri}): set TMPDIR to a plain ASCII path, or rebuild it with this project's "
            f"build (components/fmi/build.py), whose binary decodes the URI")


def shared_library(unzip_dir: str, model_identifier: str) -> Optional[str]:
    """The path to load an FMU's shared library from: the first loaded copy with the same
    bytes. Every pythonfmu FMU ships the same binary under its own name; loading one copy
    per FMU would put several copies of one C++ library (with its process-wide unique
    symbols) in the process, which is fragile at exit and wastes memory."""
    path = os.path.join(unzip_dir, "binaries", fmpy_platform, model_identifier + fmpy_extension)
    if not os.path.isfile(path):
        return None   # FMPy reports the missing binary
    with open(path, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    return _LIBRARIES.setdefault(digest, path)


def _explain(message: str) -> str:
    """pythonfmu reports a Python exception it cannot read (one raised without a value, as C
    code raises KeyboardInterrupt) as "unknown error": say what that means."""
    if message.endswith("unknown error") and "Fatal py exception" in message:
        return (message + " (pythonfmu could not read the exception: one raised without a value, "
                "e.g. KeyboardInterrupt or SystemExit from C code)")
    return message


class _Slave:
    """One FMU instance loaded with FMPy, with its own log book and timing."""

    def __init__(self, inst: Instance, unzip_dir: str):
        self.inst = inst
        self.env = next(_ENV_IDS)
        self.messages: List[LogMessage] = []
        self.seen = 0                        # messages already checked by check_log
        _LOGBOOKS[self.env] = self.messages
        _BY_NAME[inst.name] = self.messages
        self.failed = False
        self.fatal = False                   # an Error or Fatal status: only fmi2FreeInstance is allowed
        self.instantiated = False
        self.seconds = 0.0
        # The same time split by FMI call: fmi2SetReal, fmi2GetReal (with their Integer and
        # Boolean siblings), fmi2DoStep.
        self.phase_seconds = {"set_real": 0.0, "get_real": 0.0, "do_step": 0.0}
        self.pythonfmu = (inst.model_description.generationTool or "").startswith("PythonFMU")
        cb = fmi2CallbackFunctions()
        cb.logger = _LOGGER
        cb.allocateMemory = _ALLOCATE
        cb.freeMemory = _FREE
        cb.componentEnvironment = self.env
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(ctypes.byref(cb))
        self.callbacks = cb
        md = inst.model_description
        refused = _resource_uri_refused(unzip_dir, inst.model_identifier) if self.pythonfmu else None
        if refused:
            self.failed = True
            raise FmuCallError(f"{inst.label}: cannot instantiate: {refused}", inst.name)
        try:
            self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir,
                                 modelIdentifier=inst.model_identifier, instanceName=inst.name,
                                 libraryPath=shared_library(unzip_dir, inst.model_identifier))
            self.fmu.instantiate(callbacks=cb, loggingOn=True)
        except Exception as exc:
            self.failed = True
            raise FmuCallError(f"{inst.label}: cannot instantiate: {exc}{self.log_text()}", inst.name) from None
        self.instantiated = True
        dll = self.fmu.dll
        self.get_real = dll.fmi2GetReal
        self.set_real = dll.fmi2SetReal
        # fmi2Get/Set<Type> of the Integer and Boolean exchanges (fmi2Boolean is an int too)
        self.getters = {"Integer": dll.fmi2GetInteger, "Boolean": dll.fmi2GetBoolean}
        self.setters = {"Integer": dll.fmi2SetInteger, "Boolean": dll.fmi2SetBoolean}
        self.do_step = dll.fmi2DoStep
        self.component = self.fmu.component

    def log_text(self) -> str:
        lines = [f"[{m.status}] {_explain(m.message.strip())}" for m in self.messages if m.category != "logAll"]
        return ("; log: " + " | ".join(lines)) if lines else ""

    def error(self, function: str, status: int, t: float, context: str = "") -> FmuCallError:
        self.failed = True
        self.fatal = self.fatal or status >= 3
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        return FmuCallError(f"{self.inst.label} failed at t = {t:.10g} s: {function} returned {label}"
                            f"{context}{self.log_text()}", self.inst.name)

    def initialise(self, start: float, stop: float) -> None:
        """setupExperiment, enterInitializationMode, parameters by type, exitInitializationMode."""
        from fmpy.fmi1 import FMICallException

        fmu = self.fmu
        by_type: Dict[str, List] = {"Real": [], "Integer": [], "Enumeration": [], "Boolean": [], "String": []}
        for name, value in self.inst.parameters.items():
            by_type[self.inst.variables[name].type].append((self.inst.variables[name].vr, value))
        step = "fmi2SetupExperiment"
        try:
            fmu.setupExperiment(startTime=start, stopTime=stop)
            step = "fmi2EnterInitializationMode"
            fmu.enterInitializationMode()
            for kind, setter in (("Real", fmu.setReal), ("Integer", fmu.setInteger),
                                 ("Enumeration", fmu.setInteger), ("Boolean", fmu.setBoolean),
                                 ("String", fmu.setString)):
                if by_type[kind]:
                    step = f"fmi2Set{'Integer' if kind == 'Enumeration' else kind} (parameters)"
                    vrs, values = zip(*by_type[kind])
                    setter(list(vrs), list(values))
            step = "fmi2ExitInitializationMode"
            fmu.exitInitializationMode()
        except FMICallException as exc:
            raise self.error(step, exc.status, start, " during initialisation") from None
        self.check_log(start, " during initialisation")

    def check_log(self, t: float, context: str = "") -> None:
        """Fail on an error the FMU logged with an OK status. pythonfmu can only return OK or
        Fatal from most calls, so our FMUs refuse a bad value by logging it at error level and
        discarding the next step; an error logged during initialisation or an exchange is
        therefore a failure of that FMU at that time."""
        new, self.seen = self.messages[self.seen:], len(self.messages)
        bad = next((m for m in new if m.status in ("Error", "Fatal")), None)
        if bad is not None:
            self.failed = True
            raise FmuCallError(f"{self.inst.label} failed at t = {t:.10g} s: it logged an error{context}"
                               f"{self.log_text()}", self.inst.name)

    def close(self) -> None:
        if not self.instantiated:
            return
        self.instantiated = False
        try:
            if not self.fatal:
                try:
                    self.fmu.terminate()
                except Exception:
                    self.fatal = True
            if self.fatal and self.pythonfmu:
                # pythonfmu 0.7 releases its Python objects when it reports an error and
                # releases them again in fmi2FreeInstance: that double release corrupts the
                # interpreter. Such an instance is left allocated (a small leak). Our own FMUs
                # never return Error or Fatal (components/fmi/adapter.py).
                return
            # After Error/Fatal the FMI standard allows only fmi2FreeInstance. The shared
            # library stays loaded: other instances share it (see shared_library).
            self.fmu.fmi2FreeInstance(self.fmu.component)
        finally:
            _LOGBOOKS.pop(self.env, None)
            if _BY_NAME.get(self.inst.name) is self.messages:
                del _BY_NAME[self.inst.name]


# The block of :mod:`orchestrator.signals` the run's figures are written in (kept under this
# name for the callers that import it from here).
deferred_signals = signals.deferred


class _Typed:
    """An Integer or Boolean block of one FMU's inputs or outputs: an int buffer (fmi2Integer
    and fmi2Boolean are C ints) and the slots of the value vector it is gathered from (inputs)
    or written to (outputs); the value vector holds floats (true: 1.0)."""

    def __init__(self, kind: str, vrs: Sequence[int], slots: np.ndarray):
        self.kind = kind
        self.n = len(vrs)
        self.vr = (ctypes.c_uint * self.n)(*vrs)
        self.slots = slots
        self.buffer = np.zeros(self.n, dtype=np.intc)
        self.ptr = self.buffer.ctypes.data_as(ctypes.POINTER(ctypes.c_int))


class _Exchange:
    """Preallocated buffers and value references of one FMU's input or output block."""

    def __init__(self, vrs: Sequence[int], sources: Optional[np.ndarray] = None,
                 values: Optional[np.ndarray] = None, offset: int = 0):
        self.n = len(vrs)
        self.vr = (ctypes.c_uint * max(1, self.n))(*vrs)
        self.sources = sources
        if values is None:   # an input block: its own buffer, gathered from the value vector
            self.buffer = np.zeros(max(1, self.n))
            self.ptr = self.buffer.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        else:                # an output block: written straight into the value vector
            self.buffer = values
            self.ptr = ctypes.cast(values.ctypes.data + 8 * offset, ctypes.POINTER(ctypes.c_double))


def _set_typed(blocks, values: np.ndarray, comp, slave: "_Slave", t: float) -> float:
    """fmi2SetInteger / fmi2SetBoolean of a visit's Integer and Boolean inputs from the value
    vector; the seconds spent in the calls. Raises the FMU's error on a failing status."""
    spent = 0.0
    for setter, b in blocks:
        b.buffer[:] = values[b.slots]
        c0 = time.perf_counter()
        s = setter(comp, b.vr, b.n, b.ptr)
        spent += time.perf_counter() - c0
        if s > _WARNING:
            raise slave.error(f"fmi2Set{b.kind}", s, t)
    return spent


def _get_typed(blocks, values: np.ndarray, comp, slave: "_Slave", t: float) -> float:
    """fmi2GetInteger / fmi2GetBoolean of a visit's Integer and Boolean outputs into the value
    vector (as floats: true is 1.0, as a flag held in a Real was); the seconds spent."""
    spent = 0.0
    for getter, b in blocks:
        c0 = time.perf_counter()
        s = getter(comp, b.vr, b.n, b.ptr)
        spent += time.perf_counter() - c0
        if s > _WARNING:
            raise slave.error(f"fmi2Get{b.kind}", s, t)
        # fmi2Boolean: any non-zero value is true
        values[b.slots] = b.buffer if b.kind == "Integer" else b.buffer != 0
    return spent


class _Live:
    """What the watchdog's exit (:meth:`Master._abort`) needs of a run in progress; ``lock``
    is held around every observer call, so that the two threads never write at once."""

    def __init__(self, observers):
        self.observers = list(observers)
        self.lock = threading.Lock()
        self.started = self.ended = False
        self.result: Optional[RunResult] = None
        self.layout: Optional[Layout] = None
        self.slaves: Dict[str, "_Slave"] = {}
        self.phase = ["instantiation"]
        self.wall0 = time.perf_counter()


def _stuck_in(slaves: Dict[str, "_Slave"]) -> str:
    """Which instance's FMI call the main thread is in, for the watchdog's message: read
    from the main thread's frames of this module (the stepping loop's ``j``, a slave's
    method, the FMI function being called in ``initialise``)."""
    import sys

    frame = sys._current_frames().get(threading.main_thread().ident)
    loops = (Master._loop.__code__, Master._settle.__code__)
    while frame is not None:
        local = frame.f_locals
        me = local.get("self")
        if isinstance(me, _Slave):
            step = local.get("step") if frame.f_code is _Slave.initialise.__code__ else None
            call = {"__init__": "fmi2Instantiate", "close": "fmi2Terminate"}.get(frame.f_code.co_name, step)
            return f"{me.inst.label}" + (f" (in {call})" if call else "")
        if frame.f_code in loops and isinstance(local.get("j"), int) and local.get("order"):
            return f"{local['order'][local['j']].inst.label}"
        frame = frame.f_back
    return "an FMU call"


class Master:
    """Co-simulate a checked :class:`System` (module docstring)."""

    def __init__(self, system: System, algorithm: Optional[str] = None):
        self.system = system
        self.algorithm = algorithm or system.scenario.experiment.algorithm
        if self.algorithm not in ("gauss-seidel", "jacobi"):
            raise ValueError(f"algorithm must be 'gauss-seidel' or 'jacobi', got {self.algorithm!r}")
        self.schedule = system.schedule(self.algorithm)
        self.order = list(self.schedule.order)

    def run(self, observers: Sequence[Observer] = ()) -> RunResult:
        """Run to the stop time, or until an FMU fails, an observer cannot record
        (:class:`OutputError`) or SIGINT / SIGTERM arrives. The signals are caught by handlers
        installed for the run (main thread only; the previous ones are restored after it):
        they set a flag the loop reads once per communication point, so an FMU is never
        interrupted inside a call, and the run ends with status "interrupted" and
        ``signal`` set, after the observers have written what was recorded. An FMU call
        that does not return in time after the signal (:mod:`orchestrator.signals`) ends
        the run from the watchdog's thread: :meth:`_abort`."""
        with signals.deferred() as stop_flag:
            if stop_flag[0] is None:
                stop_flag[0] = signals.pending()     # arrived just before the run
            self._live = _Live(observers)
            watchdog = signals.Watchdog(self._abort)
            try:
                return self._run(observers, stop_flag)
            finally:
                watchdog.stop()

    def _abort(self, signum: int, repeated: bool) -> None:
        """The watchdog's exit (its thread, the main thread still inside an FMU call):
        the observers get ``on_end`` with status "interrupted" (so what was recorded is
        written), the registered clean-ups run, and the process exits 128 + the signal.
        Returns without doing anything when the run has ended meanwhile, or when an observer
        is busy (the watchdog tries again)."""
        live = self._live
        if not live.lock.acquire(timeout=0.5):
            return
        if live.ended:
            live.lock.release()
            return
        # The lock stays held: the main thread, if its call ever returns, stops at the next
        # observer call while this thread writes and exits.
        exp = self.system.scenario.experiment
        name = signal.Signals(signum).name
        grace = signals.REPEAT_GRACE if repeated else signals.FIRST_GRACE
        where = _stuck_in(live.slaves)
        result = live.result
        result.status = "interrupted"
        result.signal = int(signum)
        result.phase = result.phase or live.phase[0]
        t = exp.time(result.steps) if live.started else exp.start
        result.message = (f"interrupted by {name} at t = {t:.10g} s: {where} did not return within "
                          f"{grace:g} s of the {'repeated' if repeated else 'first'} signal, so the run was "
                          f"ended there ({live.phase[0]})")
        result.logs = {n: [m.as_dict() for m in s.messages] for n, s in live.slaves.items()}
        result.wall = {"total": time.perf_counter() - live.wall0, "aborted": True}
        try:
            if not live.started:
                for ob in live.observers:
                    ob.on_start(self.system, live.layout)
            for ob in live.observers:
                ob.on_end(result)
        except BaseException as exc:   # noqa: BLE001 - say so, and still leave
            result.message += f"; writing the results failed: {exc}"
        signals.run_cleanups()
        try:
            os.write(2, f"{result.message}; the results up to then are written\n".encode(errors="replace"))
        finally:
            os._exit(128 + int(signum))

    def _run(self, observers, stop_flag) -> RunResult:
        system, exp = self.system, self.system.scenario.experiment
        result = RunResult("ok", algorithm=self.algorithm, order=list(self.order))
        layout = Layout(system, self.schedule)
        values = np.zeros(layout.size)
        values[layout.constant_start:] = layout.constants
        slaves: Dict[str, _Slave] = {}
        wall0 = time.perf_counter()
        t_init = cpu0 = 0.0
        started = False
        phase = ["instantiation"]
        live = self._live
        live.result, live.layout, live.slaves, live.phase, live.wall0 = result, layout, slaves, phase, wall0
        try:
            for name in self.order:
                inst = system.instances[name]
                try:
                    folder = unzipped(inst.path)
                except (archives.ArchiveError, OSError) as exc:
                    raise FmuCallError(f"{inst.label}: {exc}", name) from None
                slaves[name] = _Slave(inst, folder)
            phase[0] = "initialisation"
            for name in self.order:
                slaves[name].initialise(exp.start, exp.stop)
            phase[0] = "stepping"
            t_init = time.perf_counter() - wall0
            cpu0 = time.process_time()
            with live.lock:
                started = live.started = True
                for ob in observers:
                    ob.on_start(system, layout)
            if stop_flag[0] is None:
                self._loop(slaves, layout, values, observers, result, stop_flag)
        except FmuCallError as exc:
            result.status = "failed"
            # The initial outputs (t_0, before the observers saw it) come from the parameters
            # and start values alone: failing there is a bad input, as in initialisation.
            result.phase = "initialisation" if phase[0] == "stepping" and result.samples == 0 else phase[0]
            result.message = str(exc)
            result.failed_instance = exc.instance
            if result.failed_time is None:
                result.failed_time = exp.time(result.steps) if started else exp.start
        except RunEnded as exc:
            result.ended = {"kind": exc.kind, "time": exc.time, "message": str(exc)}
        except OutputError as exc:
            result.status = "failed"
            result.phase = "stepping"
            result.message = str(exc)
            result.failed_time = exp.time(result.steps)
        except KeyboardInterrupt:   # raised by other code (no handler of ours in this thread)
            stop_flag[0] = stop_flag[0] or signal.SIGINT
        finally:
            wall = time.perf_counter() - wall0
            cpu = time.process_time() - cpu0 if started else 0.0
            for s in slaves.values():
                s.close()
            result.logs = {n: [m.as_dict() for m in s.messages] for n, s in slaves.items()}
            fmus = {n: s.seconds for n, s in slaves.items()}
            phases = {n: dict(s.phase_seconds) for n, s in slaves.items()}
            if not started:
                t_init = wall
            loop = wall - t_init
            result.wall = {"total": wall, "initialisation": t_init, "loop": loop, "fmus": fmus,
                           "master": loop - sum(fmus.values()), "loop_cpu": cpu, "fmu_calls": phases}
        if stop_flag[0] is not None:
            result.signal = int(stop_flag[0])
            if result.status == "ok" and result.steps < exp.n_steps:
                result.status = "interrupted"
                result.message = (f"interrupted by {signal.Signals(stop_flag[0]).name} at "
                                  f"t = {exp.time(result.steps):.10g} s")
            # (a signal after the last step leaves a complete run "ok", with its signal noted)
        with live.lock:
            if not started:  # failed before the observers started: let them start on an empty run
                for ob in observers:
                    ob.on_start(system, layout)
            for ob in observers:
                ob.on_end(result)
            live.ended = True
        return result

    # ------------------------------------------------------------------ stepping
    def _loop(self, slaves, layout: Layout, values: np.ndarray, observers, result: RunResult,
              stop_flag: List[Optional[int]]):
        exp = self.system.scenario.experiment
        sources = self.system.source_of()
        order = [slaves[n] for n in self.order]
        index = {n: i for i, n in enumerate(self.order)}

        def slots(variables, of_source):
            return np.array([layout.index[(sources[v.full] if of_source else v).full] for v in variables],
                            dtype=np.intp)

        def inputs(sl, variables):
            """The Real block and the (setter, Integer or Boolean block) pairs of some inputs."""
            by = _by_type(variables)
            reals = by.pop("Real", [])
            return (_Exchange([v.vr for v in reals], slots(reals, True)),
                    tuple((sl.setters[t], _Typed(t, [v.vr for v in vs], slots(vs, True))) for t, vs in by.items()))

        # Flat tuples: the loop below does no attribute look-ups.
        phase1 = []
        for visit, off in zip(self.schedule.visits, layout.offsets):
            sl = slaves[visit.instance]
            i, i_typed = inputs(sl, visit.inputs)
            by = _by_type(visit.outputs)
            reals = by.pop("Real", [])
            o = _Exchange([v.vr for v in reals], values=values, offset=off)
            o_typed = tuple((sl.getters[t], _Typed(t, [v.vr for v in vs], slots(vs, False))) for t, vs in by.items())
            phase1.append((index[visit.instance], sl.set_real, sl.get_real, sl.component,
                           i.vr, i.n, i.ptr, i.buffer, i.sources, o.vr, o.n, o.ptr, i_typed, o_typed))
        phase2 = []
        for name, late in self.schedule.late.items():
            if late:
                sl = slaves[name]
                i, i_typed = inputs(sl, late)
                phase2.append((index[name], sl.set_real, sl.component, i.vr, i.n, i.ptr, i.buffer, i.sources,
                               i_typed))
        phase3 = [(index[n], slaves[n].do_step, slaves[n].component) for n in self.order]
        # Seconds inside each FMU's calls, one list per FMI function (benchmarks/profile.py).
        spent_set, spent_get, spent_step = ([0.0] * len(order) for _ in range(3))

        h = exp.step
        n = exp.n_steps
        start = exp.start
        clock = time.perf_counter
        take = np.take
        on_step = [ob.on_step for ob in observers]
        lock = self._live.lock
        try:
            if self.algorithm == "jacobi":
                self._settle(phase1, phase2, values, take, spent_set, spent_get, order, start)
            for k in range(n + 1):
                t = start + k * h
                # Phase 1: each visit's inputs (sources already read), then its outputs.
                for (j, set_real, get_real, comp, ivr, i_n, iptr, ibuf, isrc, ovr, o_n, optr,
                     i_typed, o_typed) in phase1:
                    if i_n:
                        take(values, isrc, out=ibuf)
                        c0 = clock()
                        s = set_real(comp, ivr, i_n, iptr)
                        spent_set[j] += clock() - c0
                        if s > _WARNING:
                            raise order[j].error("fmi2SetReal", s, t)
                    if i_typed:
                        spent_set[j] += _set_typed(i_typed, values, comp, order[j], t)
                    if o_n:
                        c0 = clock()
                        s = get_real(comp, ovr, o_n, optr)
                        spent_get[j] += clock() - c0
                        if s > _WARNING:
                            raise order[j].error("fmi2GetReal", s, t)
                    if o_typed:
                        spent_get[j] += _get_typed(o_typed, values, comp, order[j], t)
                    if len(order[j].messages) != order[j].seen:
                        order[j].check_log(t)
                result.samples = k + 1
                with lock:
                    for f in on_step:
                        f(k, t, values)
                if k == n or stop_flag[0] is not None:
                    break
                # Phase 2: the remaining inputs, now that every source holds its t_k value.
                for j, set_real, comp, ivr, i_n, iptr, ibuf, isrc, i_typed in phase2:
                    if i_n:
                        take(values, isrc, out=ibuf)
                        c0 = clock()
                        s = set_real(comp, ivr, i_n, iptr)
                        spent_set[j] += clock() - c0
                        if s > _WARNING:
                            raise order[j].error("fmi2SetReal", s, t)
                    if i_typed:
                        spent_set[j] += _set_typed(i_typed, values, comp, order[j], t)
                    if len(order[j].messages) != order[j].seen:
                        order[j].check_log(t)
                # Phase 3: every FMU steps over [t_k, t_k + h].
                for j, do_step, comp in phase3:
                    c0 = clock()
                    s = do_step(comp, t, h, 1)
                    spent_step[j] += clock() - c0
                    if s > _WARNING:
                        result.failed_time = t
                        raise order[j].error("fmi2DoStep", s, t, f" (step to t = {exp.time(k + 1):.10g} s)")
                    if len(order[j].messages) != order[j].seen:
                        result.failed_time = t
                        order[j].check_log(t)
                result.steps = k + 1
        finally:
            for sl, s_set, s_get, s_step in zip(order, spent_set, spent_get, spent_step):
                sl.phase_seconds["set_real"] += s_set
                sl.phase_seconds["get_real"] += s_get
                sl.phase_seconds["do_step"] += s_step
                sl.seconds += s_set + s_get + s_step

    @staticmethod
    def _settle(phase1, phase2, values, take, spent_set, spent_get, order, t):
        """Jacobi at t_0: read every output and set every input, once per FMU, so that the
        feedthrough outputs at t_0 follow from the connected values rather than from the
        inputs' start values (module docstring)."""
        clock = time.perf_counter
        for _ in range(len(order)):
            for (j, set_real, get_real, comp, ivr, i_n, iptr, ibuf, isrc, ovr, o_n, optr,
                 i_typed, o_typed) in phase1:
                if o_n:
                    c0 = clock()
                    s = get_real(comp, ovr, o_n, optr)
                    spent_get[j] += clock() - c0
                    if s > _WARNING:
                        raise order[j].error("fmi2GetReal", s, t)
                if o_typed:
                    spent_get[j] += _get_typed(o_typed, values, comp, order[j], t)
                if o_n or o_typed:
                    if len(order[j].messages) != order[j].seen:
                        order[j].check_log(t)
            for j, set_real, comp, ivr, i_n, iptr, ibuf, isrc, i_typed in phase2:
                if i_n:
                    take(values, isrc, out=ibuf)
                    c0 = clock()
                    s = set_real(comp, ivr, i_n, iptr)
                    spent_set[j] += clock() - c0
                    if s > _WARNING:
                        raise order[j].error("fmi2SetReal", s, t)
                if i_typed:
                    spent_set[j] += _set_typed(i_typed, values, comp, order[j], t)
                if len(order[j].messages) != order[j].seen:
                    order[j].check_log(t)
