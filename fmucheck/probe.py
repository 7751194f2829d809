"""The child-process side of ``python -m fmus check``: one probe per process.

Run as ``python -S probe.py REQUEST.json`` (by path, with only the third-party site-packages
on the path): it imports the standard library, numpy and FMPy, nothing of this project, so
the FMU is loaded as any FMPy host would load it. A crash here is a finding for the parent,
not its death.

Protocol on stdout: ``@ phase`` lines as the probe goes (the parent names the last one when
the process dies) and one ``= {json}`` line with the answer. The process then leaves with
``os._exit(0)``, so that an exit-time crash of the FMU is only ever seen by the probe whose
subject it is (``exit``, which exits normally).

Every FMI call's status is recorded, never raised: a probe stops driving an instance after
its first status above Warning and does not free it (an instance that reported an error may
not survive fmi2FreeInstance, and after fmi2Fatal nothing may be called).
"""
from __future__ import annotations

import json
import math
import os
import sys
from ctypes import byref
from typing import Any, Dict, List, Optional

from fmpy import calloc, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                       fmi2False, fmi2Integer, fmi2Real, fmi2String, fmi2True, fmi2ValueReference)
from fmpy.logging import addLoggerProxy

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
READABLE = ("Real", "Integer", "Boolean", "Enumeration")


def progress(msg: str) -> None:
    print("@ " + msg, flush=True)


def answer(obj: Dict[str, Any]) -> None:
    print("= " + json.dumps(obj), flush=True)


def _status_of(fn, *args) -> int:
    try:
        res = fn(*args)
    except FMICallException as e:
        return int(e.status)
    return int(res) if isinstance(res, int) else OK


class Stop(Exception):
    """An FMI call returned a status above Warning: the instance is no longer driven."""

    def __init__(self, call: str, status: int, t: Optional[float], log: Optional[List] = None):
        super().__init__(f"{call} returned {STATUS[status]}")
        self.info = {"call": call, "status": status, "t": t}
        self.log = log if log is not None else []


class Instance:
    """One FMPy instance; every call returns (or records) its FMI status."""

    def __init__(self, req: Dict[str, Any], md, name: str):
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.outputs = [v for v in md.modelVariables if v.causality == "output" and v.type in READABLE]
        self.log: List[List[Any]] = []  # [status, message], in order

        def logger(env, inst, status, category, message):
            self.log.append([int(status), message.decode(errors="replace") if message else ""])
        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(logger)
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self._cb))
        progress(f"instantiate {name}")
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=req["unzipdir"],
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        try:
            self.fmu.instantiate(callbacks=self._cb, loggingOn=True)
        except Exception as e:  # FMPy raises when fmi2Instantiate returns NULL
            raise Stop(f"fmi2Instantiate ({e})", FATAL, None, self.log)
        self.c = self.fmu.component
        self.inputs = None
        if req.get("inputs_csv"):
            from fmpy.simulation import Input
            from fmpy.util import read_csv
            self.inputs = Input(self.fmu, md, read_csv(req["inputs_csv"]))

    # -- calls that raise Stop above Warning
    def check(self, call: str, status: int, t: Optional[float] = None) -> int:
        if status > WARNING:
            raise Stop(call, status, t, self.log)
        return status

    def setup(self, t0: float) -> None:
        self.check("fmi2SetupExperiment", _status_of(
            self.fmu.fmi2SetupExperiment, self.c, fmi2False, 0.0, t0, fmi2False, 0.0), t0)

    def enter_init(self) -> None:
        self.check("fmi2EnterInitializationMode", _status_of(self.fmu.fmi2EnterInitializationMode, self.c))

    def exit_init(self) -> None:
        self.check("fmi2ExitInitializationMode", _status_of(self.fmu.fmi2ExitInitializationMode, self.c))

    def step(self, t: float, h: float) -> int:
        progress(f"fmi2DoStep t = {t:g} h = {h:g}")
        return self.check(f"fmi2DoStep(t = {t:g} s, h = {h:g} s)", self.step_status(t, h), t)

    def step_status(self, t: float, h: float) -> int:
        return _status_of(self.fmu.fmi2DoStep, self.c, t, h, fmi2True)

    def terminate(self) -> None:
        self.check("fmi2Terminate", _status_of(self.fmu.fmi2Terminate, self.c))

    # -- values
    def set_status(self, name: str, value) -> int:
        v = self.vars[name]
        vr = (fmi2ValueReference * 1)(v.valueReference)
        if v.type == "Real":
            return _status_of(self.fmu.fmi2SetReal, self.c, vr, 1, (fmi2Real * 1)(float(value)))
        if v.type in ("Integer", "Enumeration"):
            return _status_of(self.fmu.fmi2SetInteger, self.c, vr, 1, (fmi2Integer * 1)(int(value)))
        if v.type == "Boolean":
            return _status_of(self.fmu.fmi2SetBoolean, self.c, vr, 1,
                              (fmi2Boolean * 1)(fmi2True if value else fmi2False))
        return _status_of(self.fmu.fmi2SetString, self.c, vr, 1, (fmi2String * 1)(str(value).encode()))

    def set(self, name: str, value, t: Optional[float] = None) -> None:
        self.check(f"fmi2Set{self.vars[name].type} {name} = {value!r}", self.set_status(name, value), t)

    def get_status(self, names: List[str]):
        """(worst status, values in the order of ``names``) of Real/Integer/Boolean variables;
        the values are None after a status above Warning."""
        values: List[Optional[float]] = [None] * len(names)
        worst = OK
        for kind, ctype in (("Real", fmi2Real), ("Integer", fmi2Integer), ("Boolean", fmi2Boolean)):
            idx = [i for i, n in enumerate(names) if _kind(self.vars[n]) == kind]
            if not idx:
                continue
            n = len(idx)
            vr = (fmi2ValueReference * n)(*[self.vars[names[i]].valueReference for i in idx])
            out = (ctype * n)()
            st = _status_of(getattr(self.fmu, f"fmi2Get{kind}"), self.c, vr, n, out)
            worst = max(worst, st)
            if st > WARNING:
                return worst, None
            for i, x in zip(idx, out):
                values[i] = float(x)
        return worst, values

    def get(self, names: List[str], t: Optional[float] = None) -> List[float]:
        st, values = self.get_status(names)
        self.check("fmi2Get* " + (names[0] + (" ..." if len(names) > 1 else "")), st, t)
        return values

    def read_outputs(self, t: Optional[float] = None) -> List[float]:
        return self.get([v.name for v in self.outputs], t) if self.outputs else []

    def apply_inputs(self, t: float, overrides: Dict[str, float]) -> None:
        if self.inputs is not None:
            try:
                self.inputs.apply(t)
            except FMICallException as e:
                raise Stop(f"{e.function} (inputs from the CSV at t = {t:g} s)", int(e.status), t, self.log)
        for name, value in overrides.items():
            self.set(name, value, t)


def start(req, md, name: str, params: Dict[str, Any], read_init: bool = False,
          overrides: Optional[Dict[str, float]] = None) -> Dict[str, Any]:
    """Instantiate, set up, set ``params``, initialise; returns the instance and, with
    ``read_init``, the outputs read in Initialization Mode and right after it."""
    inst = Instance(req, md, name)
    t0 = req["t0"]
    inst.setup(t0)
    for pname, value in params.items():
        inst.set(pname, value, t0)
    inst.enter_init()
    out: Dict[str, Any] = {"inst": inst}
    if read_init:
        inst.apply_inputs(t0, overrides or {})
        progress("outputs in Initialization Mode")
        out["init_row"] = inst.read_outputs(t0)
    inst.exit_init()
    if read_init:
        progress("outputs after Initialization Mode")
        out["post_init_row"] = inst.read_outputs(t0)
    return out


def run_steps(inst: Instance, req, schedule: List[float], t: float, rows: List, *,
              overrides=None, late=None, apply=None, late_status=None) -> float:
    """Set the inputs, read the outputs (one row) and step, for each step size of
    ``schedule``; then read the final row. ``late`` = [[k, name, value]] sets after
    initialisation, before step k's inputs."""
    overrides = overrides or {}
    for k, h in enumerate(schedule):
        for item in (late or []):
            if item[0] == k:
                st = inst.set_status(item[1], item[2])
                if late_status is not None:
                    late_status.append(st)
                inst.check(f"fmi2Set {item[1]} = {item[2]!r} after initialisation", st, t)
        if apply is None or apply[k]:
            inst.apply_inputs(t, overrides)
        rows.append(inst.read_outputs(t))
        inst.step(t, h)
        t += h
    rows.append(inst.read_outputs(t))
    return t


# ---------------------------------------------------------------------------- probes

def probe_validate(req, md):
    from fmpy.validation import validate_fmu
    return {"problems": validate_fmu(req["fmu"])}


def probe_trajectory(req, md):
    """One instance over ``schedule``: the output rows (and the init-mode rows)."""
    rows: List = []
    res: Dict[str, Any] = {"rows": rows}
    late_status: List[int] = []
    import time
    try:
        s = start(req, md, req.get("name", "traj"), req.get("params", {}), req.get("read_init", False),
                  req.get("overrides"))
        inst = s["inst"]
        res["log"] = inst.log
        res["init_row"] = s.get("init_row")
        res["post_init_row"] = s.get("post_init_row")
        t0 = time.perf_counter()
        res["t_end"] = run_steps(inst, req, req["schedule"], req["t0"], rows, overrides=req.get("overrides"),
                                 late=req.get("late"), apply=req.get("apply"), late_status=late_status)
        res["seconds"] = time.perf_counter() - t0
        res["late_status"] = late_status
        if req.get("summary"):  # a long run: only its first non-finite output and last row
            res["non_finite"] = next(([k, j] for k, row in enumerate(rows) for j, x in enumerate(row)
                                      if not math.isfinite(x)), None)
            res["rows"] = rows[-1:]
    except Stop as e:
        res["failed"] = e.info
        res.setdefault("log", e.log)
        res["late_status"] = late_status
    return res


def probe_state(req, md):
    """Steps n1, saves the state, steps n2; restores and steps n2 again; the same through
    the serialised state when the FMU declares it."""
    res: Dict[str, Any] = {}
    n1, n2, h = req["n1"], req["n2"], req["h"]
    try:
        inst = start(req, md, "state", {})["inst"]
        res["log"] = inst.log
        t = run_steps(inst, req, [h] * n1, req["t0"], [])
        progress("fmi2GetFMUstate")
        try:
            state = inst.fmu.getFMUstate()
        except FMICallException as e:
            raise Stop("fmi2GetFMUstate", int(e.status), t, inst.log)
        first: List = []
        run_steps(inst, req, [h] * n2, t, first)
        res["first"] = first
        progress("fmi2SetFMUstate")
        inst.check("fmi2SetFMUstate", _status_of(inst.fmu.fmi2SetFMUstate, inst.c, state), t)
        again: List = []
        run_steps(inst, req, [h] * n2, t, again)
        res["restored"] = again
        if req["serialize"]:
            progress("fmi2SerializeFMUstate")
            try:
                blob = inst.fmu.serializeFMUstate(state)
                res["serialized_bytes"] = len(blob)
                progress("fmi2DeSerializeFMUstate")
                state2 = inst.fmu.deSerializeFMUstate(blob)
            except FMICallException as e:
                raise Stop(e.function, int(e.status), t, inst.log)
            inst.check("fmi2SetFMUstate (deserialised)",
                       _status_of(inst.fmu.fmi2SetFMUstate, inst.c, state2), t)
            third: List = []
            run_steps(inst, req, [h] * n2, t, third)
            res["deserialized"] = third
            if req.get("second_instance"):
                # The serialised state restored into another, freshly initialised instance
                # (a checkpoint taken up by a new process or a new instance).
                other = start(req, md, "state_2", {})["inst"]
                progress("fmi2DeSerializeFMUstate into a second instance")
                try:
                    state3 = other.fmu.deSerializeFMUstate(blob)
                except FMICallException as e:
                    raise Stop(f"{e.function} (second instance)", int(e.status), t, other.log)
                other.check("fmi2SetFMUstate (second instance)",
                            _status_of(other.fmu.fmi2SetFMUstate, other.c, state3), t)
                fourth: List = []
                run_steps(other, req, [h] * n2, t, fourth)
                res["second_instance"] = fourth
    except Stop as e:
        res["failed"] = e.info
        res.setdefault("log", e.log)
    return res


def probe_reset(req, md):
    """fmi2Reset as a master that reuses an instance calls it: a run with ``params``; reset
    mid-run, then initialised with nothing set: the parameters' values in Initialization
    Mode and a run; fmi2Terminate and reset again, then the run with ``params`` again."""
    res: Dict[str, Any] = {}
    schedule, params, t0 = req["schedule"], req.get("params", {}), req["t0"]
    by_name = {v.name: v for v in md.modelVariables}
    readable = [n for n in params if _kind(by_name[n]) in ("Real", "Integer", "Boolean")]
    try:
        if req.get("fresh_instance") and readable:
            # What a fresh instance reads, for comparison with what a reset one reads.
            fresh = Instance(req, md, "fresh")
            fresh.setup(t0)
            fresh.enter_init()
            res["params_fresh"] = dict(zip(readable, fresh.get(readable, t0)))
            fresh.exit_init()
            fresh.terminate()
        inst = start(req, md, "reset", params)["inst"]
        res["log"] = inst.log
        first: List = []
        run_steps(inst, req, schedule, t0, first)
        res["first"] = first
        progress("fmi2Reset mid-run")
        inst.check("fmi2Reset (mid-run)", _status_of(inst.fmu.fmi2Reset, inst.c), t0)
        inst.setup(t0)
        inst.enter_init()
        res["params_after_reset"] = dict(zip(readable, inst.get(readable, t0))) if readable else {}
        inst.exit_init()
        defaults: List = []
        run_steps(inst, req, schedule, t0, defaults)
        res["defaults"] = defaults
        inst.terminate()
        progress("fmi2Reset after fmi2Terminate")
        inst.check("fmi2Reset (after fmi2Terminate)", _status_of(inst.fmu.fmi2Reset, inst.c), t0)
        inst.setup(t0)
        for pname, value in params.items():
            inst.set(pname, value, t0)
        inst.enter_init()
        inst.exit_init()
        again: List = []
        run_steps(inst, req, schedule, t0, again)
        res["again"] = again
    except Stop as e:
        res["failed"] = e.info
        res.setdefault("log", e.log)
    return res


def probe_starts(req, md):
    """A fresh instance in Initialization Mode: the values of every parameter and input of
    type Real, Integer or Boolean that declares a start value."""
    res: Dict[str, Any] = {}
    names = [v.name for v in md.modelVariables if v.start is not None and v.causality in ("parameter", "input")
             and _kind(v) in ("Real", "Integer", "Boolean")]
    try:
        inst = Instance(req, md, "starts")
        res["log"] = inst.log
        inst.setup(req["t0"])
        inst.enter_init()
        res["values"] = dict(zip(names, inst.get(names, req["t0"]))) if names else {}
    except Stop as e:
        res["failed"] = e.info
        res.setdefault("log", e.log)
    return res


def probe_pair(req, md):
    """Two instances stepped alternately in this process: A with ``a``, B with ``b``
    (each {"params", "overrides"})."""
    res: Dict[str, Any] = {"a": [], "b": []}
    a_cfg, b_cfg = req["a"], req["b"]
    try:
        insts = {"a": Instance(req, md, "instance_a"), "b": Instance(req, md, "instance_b")}
        t0 = req["t0"]
        for key, cfg in (("a", a_cfg), ("b", b_cfg)):
            insts[key].setup(t0)
        for key, cfg in (("a", a_cfg), ("b", b_cfg)):
            for pname, value in cfg["params"].items():
                insts[key].set(pname, value, t0)
        for key in ("a", "b"):
            insts[key].enter_init()
        for key in ("a", "b"):
            insts[key].exit_init()
        t = t0
        for k, h in enumerate(req["schedule"] + [None]):
            for key, cfg in (("a", a_cfg), ("b", b_cfg)):
                inst = insts[key]
                inst.apply_inputs(t, cfg["overrides"])
                res[key].append(inst.read_outputs(t))
                if h is not None:
                    inst.step(t, h)
            if h is not None:
                t += h
    except Stop as e:
        res["failed"] = e.info
        res.setdefault("log", e.log)
    return res


def probe_fixed_parameter(req, md):
    """Sets a fixed parameter after initialisation: its status, the value read back and the
    log messages from then on."""
    name, value, h = req["parameter"], req["value"], req["h"]
    res: Dict[str, Any] = {}
    try:
        inst = start(req, md, "fixed", {})["inst"]
        t = run_steps(inst, req, [h], req["t0"], [])
        before = inst.get([name], t)[0]
        n_log = len(inst.log)
        progress(f"set fixed parameter {name} after initialisation")
        res["set_status"] = st = inst.set_status(name, value)
        res["before"] = before
        res["log"] = inst.log[n_log:]
        if st > WARNING:
            return res
        st, got = inst.get_status([name])
        res["get_status"] = st
        res["readback"] = got[0] if got else None
        res["log"] = inst.log[n_log:]
    except Stop as e:
        res["failed"] = e.info
        res.setdefault("log", e.log)
    return res


def probe_nan_input(req, md):
    """A NaN on one input after a normal step: the status of the set, of the next step, and
    whether the instance still answers a get."""
    name, h = req["input"], req["h"]
    res: Dict[str, Any] = {}
    try:
        inst = start(req, md, "nan", {})["inst"]
        t = run_steps(inst, req, [h], req["t0"], [])
    except Stop as e:
        res["failed"] = e.info
        res.setdefault("log", e.log)
        return res
    n_log = len(inst.log)
    progress(f"set {name} = NaN")
    res["set_status"] = st = inst.set_status(name, float("nan"))
    if st <= WARNING:
        progress("fmi2DoStep after the NaN")
        res["step_status"] = st = inst.step_status(t, h)
    if st < FATAL:
        progress("fmi2Get after the refusal")
        names = [v.name for v in inst.outputs] or [name]
        st, got = inst.get_status(names)
        res["get_status"] = st
    res["log"] = inst.log[n_log:]
    return res


def probe_dependencies(req, md):
    """At one communication point, perturbs each input in turn from its current value (a Real
    by 1 %, an Integer by one, a Boolean flipped) and lists the outputs that move (bitwise),
    then restores it."""
    res: Dict[str, Any] = {"moved": {}, "unsteady": []}
    h = req["h"]
    try:
        inst = start(req, md, "deps", {})["inst"]
        t = run_steps(inst, req, [h] * req["n"], req["t0"], [])
        names = [v.name for v in inst.outputs]
        y0 = inst.read_outputs(t)
        again = inst.read_outputs(t)
        res["unsteady"] = [n for n, a, b in zip(names, y0, again) if not _same(a, b)]
        for name in req["inputs"]:
            st, got = inst.get_status([name])
            v = inst.vars[name]
            base = got[0] if got else float(v.start in ("true", "1") if v.type == "Boolean" else v.start or 0.0)
            value = (not base if v.type == "Boolean" else
                     nudge(v, base, req.get("frac", 0.01)) if v.type == "Real" else step_integer(v, base))
            progress(f"perturb {name}")
            inst.set(name, value, t)
            y1 = inst.read_outputs(t)
            inst.set(name, base, t)
            y2 = inst.read_outputs(t)
            res["moved"][name] = [n for n, a, b in zip(names, y0, y1) if not _same(a, b)]
            restored = [n for n, a, b in zip(names, y0, y2) if not _same(a, b)]
            if restored:
                res["unsteady"] = sorted(set(res["unsteady"]) | set(restored))
    except Stop as e:
        res["failed"] = e.info
        res.setdefault("log", e.log)
    return res


def nudge(v, base: float, frac: float) -> float:
    """``base`` moved by ``frac`` of max(1, |base|), up or down to stay within the variable's
    min/max (``base`` itself when neither fits)."""
    d = frac * max(1.0, abs(base))
    lo = None if v.min is None else float(v.min)
    hi = None if v.max is None else float(v.max)
    for cand in (base + d, base - d, base + d / 100, base - d / 100):
        if (lo is None or cand >= lo) and (hi is None or cand <= hi) and cand != base:
            return cand
    return base


def step_integer(v, base: float) -> int:
    """An Integer (or Enumeration) input one up from ``base``, or one down at its max."""
    hi = None if v.max is None else float(v.max)
    return int(base) + 1 if hi is None or base + 1 <= hi else int(base) - 1


def _kind(v) -> str:
    return "Integer" if v.type == "Enumeration" else v.type


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def probe_exit(req, md):
    """Run, terminate and free with FMPy (freeInstance unloads the library), then leave
    normally: the parent judges the exit code."""
    res: Dict[str, Any] = {}
    try:
        inst = start(req, md, "exit", {})["inst"]
        run_steps(inst, req, req["schedule"], req["t0"], [])
        inst.terminate()
        progress("freeInstance (and unload)")
        inst.fmu.freeInstance()
        res["freed"] = True
    except Stop as e:
        res["failed"] = e.info
        res.setdefault("log", e.log)
    return res


PROBES = {name[len("probe_"):]: fn for name, fn in globals().items() if name.startswith("probe_")}


def main() -> None:
    with open(sys.argv[1]) as f:
        req = json.load(f)
    progress("read model description")
    md = read_model_description(req["fmu"], validate=False)
    res = PROBES[req["probe"]](req, md)
    answer(res)
    if req["probe"] == "exit":
        progress("process exit")
        sys.stdout.flush()
        return  # a normal interpreter exit, with the native finalisers
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
