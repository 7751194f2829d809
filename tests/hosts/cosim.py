"""A checked :class:`~orchestrator.system.System` run in libcosim through libcosimpy's API
(not SSP): each FMU added as a slave, the scenario's parameter values set as initial values,
every scalar connection made (Real, Integer or Boolean), the recorded variables observed,
fixed steps of the scenario's step.

libcosim steps Jacobi style (every slave steps, then every connection is transferred), so
the project's master with ``algorithm="jacobi"`` is the run to compare with.

Time: libcosim counts time in integer nanoseconds, so ``h`` must be a whole number of them;
its t_k = k * h_ns * 1e-9 can differ from the master's start + k h in the last bit.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from orchestrator.system import System, Variable

NS = 1_000_000_000
# The types a time-series observer of libcosimpy 0.0.6 keeps.
OBSERVED = ("Real", "Integer")


def available() -> Optional[str]:
    """None if libcosimpy can be used, else why not."""
    try:
        from libcosimpy.CosimExecution import CosimExecution  # noqa: F401
    except Exception as exc:  # ImportError, or the bundled libcosimc failing to load
        return f"libcosimpy is not importable: {exc}"
    return None


@dataclass
class Execution:
    execution: object
    slaves: Dict[str, int]                 # instance name -> slave index
    slave_objects: List[object]            # kept alive as long as the execution
    observer: object
    step_ns: int
    n_steps: int


def to_ns(seconds: float) -> int:
    ns = int(round(seconds * NS))
    if abs(ns - seconds * NS) > 1e-3:
        raise ValueError(f"{seconds!r} s is not a whole number of nanoseconds")
    return ns


def build(system: System, observe: Sequence[Variable] = (), buffer_size: Optional[int] = None) -> Execution:
    """The execution of ``system``; ``observe`` the variables a time-series observer keeps
    (outputs or inputs of the instances)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)   # its default (debug) logs every FMU load

    exp = system.scenario.experiment
    if exp.start != 0.0:
        raise ValueError("libcosim starts at t = 0: the scenario must start at 0")
    step_ns = to_ns(exp.step)
    execution = CosimExecution.from_step_size(step_size=step_ns)
    slaves: Dict[str, int] = {}
    objects = []
    for name, inst in system.instances.items():
        slave = CosimLocalSlave(fmu_path=str(inst.path), instance_name=name)
        objects.append(slave)
        index = execution.add_local_slave(local_slave=slave)
        if index < 0:
            raise RuntimeError(f"libcosim cannot add {inst.label}: {_last_error()}")
        slaves[name] = index
    for name, inst in system.instances.items():
        for pname, value in inst.parameters.items():
            var = inst.variables[pname]
            setter = {"Real": execution.real_initial_value, "Integer": execution.integer_initial_value,
                      "Enumeration": execution.integer_initial_value,
                      "Boolean": execution.boolean_initial_value,
                      "String": execution.string_initial_value}[var.type]
            if not setter(slaves[name], var.vr, value):
                raise RuntimeError(f"libcosim: cannot set {var.full} = {value!r}: {_last_error()}")
    connect = {"Real": execution.connect_real_variables, "Integer": lambda *a: _connect_integers(execution, *a),
               "Boolean": execution.connect_boolean_variables}
    for link in system.links:
        s, d = link.source, link.target     # one type on both ends (orchestrator.system)
        if connect[s.type](slaves[s.instance], s.vr, slaves[d.instance], d.vr) != 0:
            raise RuntimeError(f"libcosim: cannot connect {s.full} -> {d.full}: {_last_error()}")
    observer = (CosimObserver.create_time_series(buffer_size) if buffer_size
                else CosimObserver.create_time_series())
    execution.add_observer(observer=observer)
    for v in observe:
        if v.type not in OBSERVED:
            raise ValueError(f"libcosim: {v.full} is a {v.type}: libcosimpy 0.0.6 keeps time series of "
                             f"Reals and Integers only")
        if not observer.start_time_series(slaves[v.instance], v.vr, getattr(CosimVariableType, v.type.upper())):
            raise RuntimeError(f"libcosim: cannot observe {v.full}: {_last_error()}")
    return Execution(execution, slaves, objects, observer, step_ns, exp.n_steps)


def _connect_integers(execution, *args) -> int:
    """libcosimpy 0.0.6's ``connect_integer_variables`` calls a wrapper it stores under another
    name (``__connect_int_variables``) and raises AttributeError: the same C call through it."""
    return execution._CosimExecution__connect_int_variables(execution._CosimExecution__ptr, *args)


def _last_error() -> str:
    from libcosimpy._internal import get_last_error_message

    return get_last_error_message()


def samples(ex: Execution, v: Variable, n: int) -> Tuple[np.ndarray, np.ndarray]:
    """Times (s) and values of ``v`` at steps 0 .. n.

    libcosimpy 0.0.6 trims a sample list by counting the zero step numbers, which drops one
    sample whenever step 0 is among them; so step 0 is read in a call of its own (asking for
    two samples, keeping the one of step 0) and steps 1 .. n in another."""
    idx = ex.slaves[v.instance]
    read = (ex.observer.time_series_real_samples if v.type == "Real"
            else ex.observer.time_series_integer_samples)
    t0, s0, x0 = read(idx, v.vr, from_step=0, sample_count=2)
    t0, s0, x0 = t0[:1], s0[:1], x0[:1]
    times, steps, values = read(idx, v.vr, from_step=1, sample_count=n)
    if list(s0) != [0] or list(steps) != list(range(1, n + 1)):
        raise RuntimeError(f"libcosim: samples of {v.full} at steps {list(s0)} + {list(steps)[:3]}..., "
                           f"expected 0 .. {n}")
    return (np.array(list(t0) + list(times), dtype=float) / NS, np.array(list(x0) + list(values)))


def run(system: System, variables: Sequence[Variable]) -> Tuple[np.ndarray, np.ndarray, float]:
    """Co-simulate ``system`` in libcosim: times (n + 1), the values of ``variables`` (Reals
    and Integers; n + 1 rows, t = 0 first) and the wall time of the stepping (s)."""
    import time

    ex = build(system, variables)
    n = ex.n_steps
    t0 = time.perf_counter()
    if not ex.execution.step(n):
        raise RuntimeError(f"libcosim: the execution failed: {_last_error()}")
    wall = time.perf_counter() - t0
    status = ex.execution.status()
    if status.current_time != n * ex.step_ns:
        raise RuntimeError(f"libcosim stopped at {status.current_time} ns, expected {n * ex.step_ns}")
    times = None
    data = np.zeros((n + 1, len(variables)))
    for j, v in enumerate(variables):
        t, x = samples(ex, v, n)
        times = t if times is None else times
        data[:, j] = x
    return times, data, wall
