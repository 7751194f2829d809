"""Does an FMU's output react to the inputs the loop sets before reading it?

Under Gauss-Seidel (orchestrator.master) an FMU's connected inputs are set to their t_k
values before its feedthrough outputs are read at t_k: the controller's ``mu`` follows the
estimate and the reference of t_k, the paper's loop. A controller that computes ``mu`` in
``do_step`` instead gives the master, at t_k, the command it computed from the inputs of
t_{k-1}, whatever its ModelStructure says (pythonfmu writes no dependencies at all, which
FMI 2.0 reads as "depends on every input"): the loop then runs with a one-step delay, and the
tracking degrades with no error anywhere (the C-PD in W1: pitch RMSE 7.9 deg instead of
3.7 deg).

:func:`check` finds it before the run: for each FMU not built by this project (ours declare
their dependencies and compute outputs on get, tests/fmi/contract.py) whose outputs feed
another FMU and are read after some of its inputs were set in the same communication point,
it loads a second, throwaway instance with the run's parameters, perturbs each such input
in turn (by 1e-3 of its start value, at least 1e-3; Real inputs and outputs only, since a
flag or a count cannot be moved by a small amount) and reads the outputs. An output that
moves with none of them, but does once the perturbed inputs are held over a step, is computed
in ``do_step``: the run's notes (printed as warnings) name it, the one-step delay and the fix
(one note per port, e.g. ``controller.mu``). The run's own instances are
never touched by the probe, so its results are what they would be without it.
"""
from __future__ import annotations

import re
import zipfile
from typing import Dict, List, Optional, Sequence, Tuple

from .system import Instance, System, Variable

# How far an input is moved to see whether an output follows it: relative to its start
# value, and at least this absolutely.
PERTURBATION = 1e-3
# At most this many inputs are perturbed per FMU (each costs two calls).
MAX_INPUTS = 200
GUIDE = "docs/guide/own-controller.md"


def expected(system: System, algorithm: str) -> Dict[str, List[Tuple[Variable, Tuple[Variable, ...]]]]:
    """Per instance, the outputs connected to another FMU that the schedule of ``algorithm``
    reads after setting, in the same communication point, inputs they depend on (declared,
    or all inputs when undeclared), each with those inputs; Real outputs and inputs only.
    Empty under Jacobi: it reads every output before it sets any input."""
    out: Dict[str, List[Tuple[Variable, Tuple[Variable, ...]]]] = {}
    if algorithm != "gauss-seidel":
        return out
    feeding = {l.source.full for l in system.links}
    already: Dict[str, List[Variable]] = {}
    for visit in system.schedule(algorithm).visits:
        set_now = already.setdefault(visit.instance, [])
        set_now.extend(visit.inputs)
        for o in visit.outputs:
            # Reals only: an Integer or Boolean cannot be moved by a small amount
            if o.full not in feeding or o.type != "Real":
                continue
            deps = tuple(v for v in set_now
                         if v.type == "Real" and (o.depends_on is None or v.name in o.depends_on))
            if deps:
                out.setdefault(visit.instance, []).append((o, deps))
    return out


def ours(inst: Instance) -> bool:
    """Built by components.fmi.build (it records its source hash)."""
    try:
        with zipfile.ZipFile(inst.path) as z:
            return "resources/source_hash.txt" in z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def check(system: System, algorithm: Optional[str] = None) -> List[str]:
    """The notes on outputs that do not follow their inputs (module docstring)."""
    algorithm = algorithm or system.scenario.experiment.algorithm
    notes = []
    for name, outputs in expected(system, algorithm).items():
        inst = system.instances[name]
        if ours(inst):
            continue
        if getattr(inst.model_description.coSimulation, "canBeInstantiatedOnlyOncePerProcess", False):
            notes.append(f"feedthrough: {inst.label} can be instantiated only once per process: whether its "
                         f"outputs follow their inputs within a step was not checked")
            continue
        try:
            late = _probe(system, inst, outputs)
        except Exception as exc:   # a probe that fails says so and never stops the run
            notes.append(f"feedthrough: {inst.label}: could not check whether its outputs follow their inputs "
                         f"within a step ({exc})")
            continue
        ports: Dict[Tuple[str, bool], List[Tuple[Variable, Tuple[Variable, ...]]]] = {}
        for o, deps, stepped in late:
            ports.setdefault((_port(o.name), stepped), []).append((o, deps))
        for (port, stepped), outs in ports.items():
            deps = tuple(dict.fromkeys(v for _, d in outs for v in d))
            what = (f"{inst.name}.{port}" if len(outs) == 1 and outs[0][0].name == port else
                    f"{inst.name}.{port} ({', '.join(o.name for o, _ in outs)})")
            declared = ("its ModelStructure declares that dependency" if all(o.depends_on is not None for o, _ in outs)
                        else "its ModelStructure declares no dependencies, which FMI 2.0 reads as all inputs")
            names = ", ".join(v.name for v in deps[:3]) + (f" and {len(deps) - 3} more" if len(deps) > 3 else "")
            head = (f"feedthrough: {what} of {inst.label} does not change when {names} change, though the "
                    f"Gauss-Seidel schedule sets them before reading it ({declared})")
            if stepped:
                notes.append(f"{head}; it changes only after a step: it is computed in fmi2DoStep, so the loop runs "
                             f"with a one-step delay ({port} at t_k is computed from the inputs of t_(k-1)). Fix: "
                             f"compute it from the inputs when it is read (in the output's getter) and declare its "
                             f"dependencies in ModelStructure ({GUIDE})")
            else:
                notes.append(f"{head}; it does not change after a step either: it does not follow its inputs at "
                             f"all, or only with a delay. If it is a command, compute it from the inputs when it is "
                             f"read (in the output's getter) ({GUIDE})")
    return notes


def _probe(system: System, inst: Instance, outputs: Sequence[Tuple[Variable, Tuple[Variable, ...]]]):
    """[(output, inputs, moved after a step)] for the outputs that follow none of their inputs."""
    from .master import _Slave, unzipped

    exp = system.scenario.experiment
    probe = _Slave(inst, unzipped(inst.path))
    try:
        probe.initialise(exp.start, exp.stop)
        fmu = probe.fmu
        outs = [o for o, _ in outputs]
        vrs = [o.vr for o in outs]
        inputs = list(dict.fromkeys(v for _, deps in outputs for v in deps))[:MAX_INPUTS]
        base = {v.full: _start(v) for v in inputs}
        fmu.setReal([v.vr for v in inputs], [base[v.full] for v in inputs])
        y0 = fmu.getReal(vrs)
        moved = [False] * len(outs)
        for v in inputs:
            fmu.setReal([v.vr], [base[v.full] + _delta(base[v.full])])
            y = fmu.getReal(vrs)
            fmu.setReal([v.vr], [base[v.full]])
            moved = [m or a != b for m, a, b in zip(moved, y, y0)]
            if all(moved):
                return []
        # Every input perturbed and held over a step, each by its own amount and sign (equal
        # ones could cancel: x_hat.x and x_ref.x): an output computed in do_step moves now.
        fmu.setReal([v.vr for v in inputs],
                    [base[v.full] + (-1) ** i * (1.0 + 0.37 * i) * _delta(base[v.full]) for i, v in enumerate(inputs)])
        fmu.doStep(currentCommunicationPoint=exp.start, communicationStepSize=exp.step)
        y1 = fmu.getReal(vrs)
        return [(o, deps, a != b) for (o, deps), m, a, b in zip(outputs, moved, y1, y0) if not m]
    finally:
        probe.close()


def _port(name: str) -> str:
    """``mu.surge`` -> ``mu``, ``tau_pred[3].X`` -> ``tau_pred``."""
    return re.split(r"[.\[]", name, maxsplit=1)[0]


def _start(v: Variable) -> float:
    try:
        return float(v.start)
    except (TypeError, ValueError):
        return 0.0


def _delta(x: float) -> float:
    return max(PERTURBATION * abs(x), PERTURBATION)
