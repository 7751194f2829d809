"""Drive one FMU through FMPy and its model in-process with the same inputs, for the per-FMU
test groups. Each group describes its FMU with an :class:`FmuCase`."""
from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import sysconfig
import textwrap
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy

from components.fmi import build as fmi_build


@dataclass
class FmuCase:
    """An FMU under test: parameter overrides and an input sequence (k, t) -> {FMI name: value}."""

    name: str
    params: Dict[str, object] = field(default_factory=dict)
    inputs: Callable[[int, float], Dict[str, float]] = lambda k, t: {}
    n_steps: int = 30
    h: float = 0.1
    t0: float = 0.0
    script: Path | None = None  # for an FMU outside the package (test support)

    def sources(self) -> Dict[str, fmi_build.FmuSource]:
        if self.script is not None:
            return {self.name: fmi_build.FmuSource(self.name, Path(self.script))}
        return fmi_build.discover()


_BUILT: Dict[str, Path] = {}


def built(case: FmuCase, dest: Path) -> Path:
    """The FMU of ``case``, built once per test session (rebuilt when its sources changed)."""
    if case.name not in _BUILT:
        path = dest / f"{case.name}.fmu"
        if case.script is not None or not fmi_build.is_current(path):
            fmi_build.build(case.name, dest, case.sources())
        _BUILT[case.name] = path
    return _BUILT[case.name]


def slave_class(case: "FmuCase"):
    src = case.sources()[case.name]
    spec = importlib.util.spec_from_file_location(f"_test_{src.script.stem}", src.script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return getattr(mod, case.name)


def real_outputs(slave) -> List[int]:
    """The value references of an in-process slave's Real outputs (what its get_real reads)."""
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    return [vr[n] for p in slave.OUTPUTS for n, t in zip(p.fmi_names(), p.type_list()) if t == "Real"]


class Instance:
    """One FMPy instance of an FMU, with its log."""

    _extracted: Dict[str, str] = {}

    def __init__(self, path: Path, name: str, params: Dict[str, object], t0: float = 0.0,
                 initialise: bool = True):
        self.md = read_model_description(str(path))
        self.fmu_path = path
        key = str(path)
        if key not in Instance._extracted:
            Instance._extracted[key] = extract(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log: List[str] = []

        def logger(env, inst, status, category, message):
            self.log.append(message.decode() if message else "")
        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(logger)
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self._cb))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=Instance._extracted[key],
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self._cb, loggingOn=True)
        self.fmu.setupExperiment(startTime=t0)
        self.fmu.enterInitializationMode()
        for pname, value in params.items():
            self.set(pname, value)
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self._out_vr = [self.vars[n].valueReference for n in self.outputs]
        # Per type: the getter, the value references and where their values go in a row
        getters = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger, "Boolean": self.fmu.getBoolean}
        types = [self.vars[n].type for n in self.outputs]
        self._out_groups = [(getters[t], [vr for vr, u in zip(self._out_vr, types) if u == t],
                             [i for i, u in enumerate(types) if u == t]) for t in getters if t in types]
        if initialise:   # else the caller is still in Initialization Mode
            self.fmu.exitInitializationMode()

    def set(self, name: str, value) -> None:
        v = self.vars[name]
        if v.type == "Real":
            self.fmu.setReal([v.valueReference], [float(value)])
        elif v.type == "Integer" and isinstance(value, str):    # a choice, by its item's name
            from orchestrator.system import choice_items
            self.fmu.setInteger([v.valueReference], [choice_items(self.fmu_path)[name][value]])
        elif v.type == "Integer":
            self.fmu.setInteger([v.valueReference], [int(value)])
        elif v.type == "Boolean":
            self.fmu.setBoolean([v.valueReference], [bool(value)])
        else:
            self.fmu.setString([v.valueReference], [str(value)])

    def get_outputs(self) -> np.ndarray:
        """Every output as a float (a Boolean's true: 1.0), read with its type's getter."""
        row = np.zeros(len(self._out_vr))
        for getter, vrs, where in self._out_groups:
            row[where] = getter(vrs)
        return row

    def step(self, case: FmuCase, k: int) -> np.ndarray:
        """Set the inputs of step k, read the outputs at t_k, then do the step."""
        t = case.t0 + k * case.h
        for name, value in case.inputs(k, t).items():
            self.set(name, value)
        y = self.get_outputs()
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=case.h)
        return y

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def run_fmu(path: Path, case: FmuCase, k0: int = 0, n: int | None = None, inst: Instance | None = None) -> np.ndarray:
    inst = inst or Instance(path, case.name.lower(), case.params, case.t0)
    return np.array([inst.step(case, k) for k in range(k0, k0 + (n or case.n_steps))])


def run_model(case: FmuCase) -> np.ndarray:
    """The same model, in-process, through the Component interface and the adapter's port map."""
    cls = slave_class(case)
    model = cls.make_model(case.params)
    ports_in = {p.name: (p.fmi_names(), np.array(p.start_list(), dtype=float)) for p in cls.INPUTS}
    out_names = [n for p in cls.OUTPUTS for n in p.fmi_names()]
    rows = []
    for k in range(case.n_steps):
        t = case.t0 + k * case.h
        given = case.inputs(k, t)
        for names, arr in ports_in.values():
            for i, n in enumerate(names):
                if n in given:
                    arr[i] = given[n]
        inputs = {name: arr.copy() for name, (_, arr) in ports_in.items()}
        out = model.output(t, inputs)
        rows.append(np.concatenate([np.asarray(out[p.name], dtype=float) for p in cls.OUTPUTS]))
        model.advance(t, case.h, inputs)
    names_fmu = out_names
    return np.array(rows), names_fmu


def run_isolated(path: Path, case: FmuCase, n_steps: int, tmp: Path) -> dict:
    """Load and step the FMU in a Python process where this project cannot be imported: no
    site processing (so the editable install's path hook is absent), only the third-party
    site-packages on the path, and a working directory outside the checkout."""
    inputs = {k: case.inputs(k, case.t0 + k * case.h) for k in range(n_steps)}
    from orchestrator.system import choice_items
    items = choice_items(path)     # a choice's item name to its value, as a master sets it
    params = {n: items[n][v] if n in items and isinstance(v, str) else v for n, v in case.params.items()}
    script = tmp / "isolated.py"
    script.write_text(textwrap.dedent(f"""
        import json, sys
        try:
            import components
            print(json.dumps({{"error": "components importable from " + str(components.__file__)}}))
            sys.exit(0)
        except ImportError:
            pass
        from fmpy import read_model_description, extract
        from fmpy.fmi2 import FMU2Slave
        path = {str(path)!r}
        md = read_model_description(path)
        vars = {{v.name: v for v in md.modelVariables}}
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="iso")
        fmu.instantiate()
        fmu.setupExperiment(startTime={case.t0})
        fmu.enterInitializationMode()
        params = json.loads({json.dumps(json.dumps(params))})
        for n, val in params.items():
            v = vars[n]
            if v.type == "Real": fmu.setReal([v.valueReference], [float(val)])
            elif v.type == "Integer": fmu.setInteger([v.valueReference], [int(val)])
            elif v.type == "Boolean": fmu.setBoolean([v.valueReference], [bool(val)])
            else: fmu.setString([v.valueReference], [str(val)])
        fmu.exitInitializationMode()
        outs = [v for v in md.modelVariables if v.causality == "output"]
        get = {{"Real": fmu.getReal, "Integer": fmu.getInteger, "Boolean": fmu.getBoolean}}
        put = {{"Real": (fmu.setReal, float), "Integer": (fmu.setInteger, int), "Boolean": (fmu.setBoolean, bool)}}
        inputs = json.loads({json.dumps(json.dumps({str(k): v for k, v in inputs.items()}))})
        rows = []
        for k in range({n_steps}):
            t = {case.t0} + k * {case.h}
            for n, val in inputs[str(k)].items():
                setter, kind = put[vars[n].type]
                setter([vars[n].valueReference], [kind(val)])
            rows.append([float(get[v.type]([v.valueReference])[0]) for v in outs])
            fmu.doStep(t, {case.h})
        fmu.terminate()
        fmu.freeInstance()
        print(json.dumps({{"rows": rows}}), flush=True)
        # A normal exit: it must return 0 (components/fmi/teardown.py).
    """))
    site = sysconfig.get_paths()["purelib"]
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env["PYTHONPATH"] = site
    proc = subprocess.run([sys.executable, "-S", str(script)], cwd=tmp, env=env,
                          capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:
        raise AssertionError(f"isolated run failed (exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])
