"""The C-PD closed loop stepped in-process: the paper's loop written out by hand, no FMI and
no graph (a second implementation to compare the co-simulation with, and the baseline of the
master's overhead in ``benchmarks/bench_master.py``).

Each model is the one its FMU wraps, built by the FMU class's ``make_model`` with the
parameter values of :func:`orchestrator.scenario.resolve_parameters` (the scenario's own
values and bindings, as the master sets them). Per communication point t_k = t_0 + k h,
k = 0 .. n:

1. vehicle:    eta_k, nu_k, y_k from its state at t_k (no feedthrough);
2. waves:      tau_E(t_k) at the true pose (eta_k, nu_k), eq. `wave_forces`;
3. EKF:        x_hat_k from y_k (measurement update);
4. reference:  x_ref_k;
5. controller: mu_k from x_hat_k and x_ref_k, eq. `PIDcontrol`;

then (k < n) every model advances over [t_k, t_k + h] with its inputs held: the vehicle
with mu_k and tau_E(t_k), the EKF predicts with mu_k. An input a model is not given keeps
its FMU start value. The scenario must wire exactly this loop (:data:`WIRING`); anything
else is refused rather than silently simulated differently.
"""
from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field
from typing import Dict, List, Tuple

import numpy as np

from .scenario import Scenario, resolve_parameters, split_reference

# Loop role -> model identifier of its FMU.
ROLES = {"vehicle": "Vehicle", "waves": "WaveField", "ekf": "EKF", "reference": "Reference",
         "controller": "CPD"}
# The connections of the C-PD loop, by role: (from role, port) -> (to role, port).
WIRING = (
    (("vehicle", "eta"), ("waves", "eta")),
    (("vehicle", "nu"), ("waves", "nu")),
    (("waves", "tau_E"), ("vehicle", "tau_E")),
    (("vehicle", "y"), ("ekf", "y")),
    (("controller", "mu"), ("ekf", "mu")),
    (("ekf", "x_hat"), ("controller", "x_hat")),
    (("reference", "x_ref"), ("controller", "x_ref")),
    (("controller", "mu"), ("vehicle", "mu")),
)


def slave_class(model_identifier: str):
    """The FMU class of a model identifier, imported as a module of the package."""
    from components.fmi import build

    sources = build.discover()
    if model_identifier not in sources:
        raise ValueError(f"unknown FMU {model_identifier!r}; known: {sorted(sources)}")
    script = sources[model_identifier].script
    rel = script.relative_to(build.PACKAGE_DIR.parent).with_suffix("")
    return getattr(importlib.import_module(".".join(rel.parts)), model_identifier)


def declared_parameters(cls) -> Dict[str, str]:
    """FMI parameter name -> FMI type of an FMU class; a choice is an "Enumeration" here, so
    that its item names pass as they are to the class's ``make_model``."""
    return {name: "Enumeration" if p.choices else p.fmi_type() for p in cls.PARAMETERS
            for name in p.fmi_names()}


@dataclass
class InProcessResult:
    names: List[str]                      # "<instance>.<FMI variable>" per column
    times: np.ndarray                     # (n + 1,)
    data: np.ndarray                      # (n + 1, len(names))
    wall: float = 0.0                     # seconds in the loop
    cpu: float = 0.0                      # process CPU seconds in the loop
    model_seconds: Dict[str, float] = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.names.index(name)]


class InProcessLoop:
    """The C-PD loop of a scenario, in-process (module docstring)."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.instance: Dict[str, str] = {}     # role -> scenario instance name
        for role, ident in ROLES.items():
            names = [n for n, spec in scenario.fmus.items() if spec.fmu == ident]
            if len(names) != 1:
                raise ValueError(f"the in-process C-PD loop needs exactly one instance of FMU {ident} "
                                 f"(role {role}); scenario {scenario.name} has {names}")
            self.instance[role] = names[0]
        extra = sorted(set(scenario.fmus) - set(self.instance.values()))
        if extra:
            raise ValueError(f"the in-process C-PD loop has no place for the instances {extra}")
        expected = {(f"{self.instance[a]}.{pa}", f"{self.instance[b]}.{pb}") for (a, pa), (b, pb) in WIRING}
        given = {(c.source, c.target) for c in scenario.connections}
        if given != expected:
            raise ValueError(f"scenario {scenario.name} is not wired as the C-PD loop: missing "
                             f"{sorted(expected - given)}, extra {sorted(given - expected)}")
        self.classes = {role: slave_class(ident) for role, ident in ROLES.items()}
        self.models = {}
        for role, cls in self.classes.items():
            name = self.instance[role]
            values = resolve_parameters(scenario, name, declared_parameters(cls), ROLES[role])
            self.models[role] = cls.make_model(values)
        self.columns = self._columns()

    def _ports(self, role: str) -> Dict[str, Tuple[str, str, int]]:
        """FMI name -> ("in" | "out", port, element) for one model, inputs first (the
        model-description order)."""
        cls = self.classes[role]
        out = {}
        for kind, ports in (("in", cls.INPUTS), ("out", cls.OUTPUTS)):
            for p in ports:
                for i, name in enumerate(p.fmi_names()):
                    out[name] = (kind, p.name, i)
        return out

    def _columns(self) -> List[Tuple[str, str, str, str, int]]:
        """(column name, role, "in" | "out", port, element) of every recorded variable."""
        role_of = {inst: role for role, inst in self.instance.items()}
        cols = []
        if self.scenario.record is None:
            for inst in self.scenario.fmus:
                role = role_of[inst]
                cols += [(f"{inst}.{n}", role, k, p, i) for n, (k, p, i) in self._ports(role).items() if k == "out"]
            return cols
        seen = set()
        for ref in self.scenario.record:
            inst, var = split_reference(ref)
            role = role_of[inst]
            ports = self._ports(role)
            names = [var] if var in ports else [n for n in ports if n.startswith(var + ".") or n.startswith(var + "[")]
            if not names:
                raise ValueError(f"output.record: {inst} has no variable or prefix {var!r}")
            for n in names:
                if f"{inst}.{n}" not in seen:
                    seen.add(f"{inst}.{n}")
                    cols.append((f"{inst}.{n}",) + (role,) + ports[n])
        return cols

    def run(self) -> InProcessResult:
        exp = self.scenario.experiment
        m = self.models
        vehicle, waves, ekf, reference, controller = (m["vehicle"], m["waves"], m["ekf"], m["reference"],
                                                      m["controller"])
        # Each model's inputs, at their FMU start values until the loop sets them.
        inputs = {role: {p.name: np.array(p.start_list()) for p in cls.INPUTS}
                  for role, cls in self.classes.items()}
        vin, win, ein, rin, cin = (inputs[r] for r in ("vehicle", "waves", "ekf", "reference", "controller"))
        n, h = exp.n_steps, exp.step
        times = np.zeros(n + 1)
        data = np.zeros((n + 1, len(self.columns)))
        picks = [(role, kind, port, i) for _, role, kind, port, i in self.columns]
        seconds = {role: 0.0 for role in ROLES}
        clock = time.perf_counter
        cpu0 = time.process_time()
        wall0 = clock()
        for k in range(n + 1):
            t = exp.start + k * h
            c0 = clock()
            yv = vehicle.output(t, vin)
            c1 = clock()
            win["eta"], win["nu"] = yv["eta"], yv["nu"]
            yw = waves.output(t, win)
            c2 = clock()
            vin["tau_E"] = yw["tau_E"]
            ein["y"] = yv["y"]
            ye = ekf.output(t, ein)
            c3 = clock()
            yr = reference.output(t, rin)
            c4 = clock()
            cin["x_hat"], cin["x_ref"] = ye["x_hat"], yr["x_ref"]
            yc = controller.output(t, cin)
            c5 = clock()
            vin["mu"] = ein["mu"] = yc["mu"]
            seconds["vehicle"] += c1 - c0
            seconds["waves"] += c2 - c1
            seconds["ekf"] += c3 - c2
            seconds["reference"] += c4 - c3
            seconds["controller"] += c5 - c4

            outs = {"vehicle": yv, "waves": yw, "ekf": ye, "reference": yr, "controller": yc}
            times[k] = t
            data[k] = [(outs[role] if kind == "out" else inputs[role])[port][i] for role, kind, port, i in picks]
            if k == n:
                break
            c0 = clock()
            vehicle.advance(t, h, vin)
            c1 = clock()
            waves.advance(t, h, win)
            c2 = clock()
            ekf.advance(t, h, ein)
            c3 = clock()
            reference.advance(t, h, rin)
            c4 = clock()
            controller.advance(t, h, cin)
            c5 = clock()
            seconds["vehicle"] += c1 - c0
            seconds["waves"] += c2 - c1
            seconds["ekf"] += c3 - c2
            seconds["reference"] += c4 - c3
            seconds["controller"] += c5 - c4
        wall = clock() - wall0
        cpu = time.process_time() - cpu0
        return InProcessResult([c[0] for c in self.columns], times, data, wall, cpu,
                               {self.instance[r]: s for r, s in seconds.items()})


def run_inprocess(scenario: Scenario) -> InProcessResult:
    """Build the C-PD loop of ``scenario`` and run it (module docstring)."""
    return InProcessLoop(scenario).run()
