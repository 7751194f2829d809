"""A test FMU for the master: two accumulators with a feedthrough output, a seeded noise
output, a clock, parameters of every FMI type, and a failure switch.

    s_0 = s0, s_{k+1} = s_k + h u_k  (state outputs s.a, s.b)
    y = s + gain u                 (feedthrough outputs y.a, y.b)
    n = N(0, 1) draw k of noise_seed (state output n.v, 0 unless noise is on)
    clock = t                      (state output clock.v)
    r = rate t                     (state output r.v)
    echo = [dt, mission_start]     (parameters, to check the scenario bindings)

``fail_at`` >= 0 makes the FMU fail from that time on: ``fail_mode`` "raise" (output raises),
"nan" (y becomes NaN, so the FMU it feeds rejects its input), "step" (do_step raises),
"silent" (do_step raises an exception without a message), "base" (do_step raises
SystemExit, which is not an Exception) or "hang" (do_step never returns: a call stuck in
the FMU's Python code).
"""
import time

import numpy as np

from components.component import Component
from components.fmi.adapter import ComponentSlave, Param, Port


class ProbeModel(Component):
    def __init__(self, gain, fail_at, fail_mode, noise_seed, noise, rate, echo, s0):
        self.gain, self.fail_at, self.fail_mode, self.rate = gain, fail_at, fail_mode, rate
        self.noise_seed, self.noise = noise_seed, noise
        self.echo = np.array(echo, dtype=float)
        self.s = np.full(2, float(s0))
        self.k = 0

    def _failing(self, t):
        return self.fail_at >= 0.0 and t >= self.fail_at - 1e-9

    def output(self, t, inputs):
        u = inputs["u"]
        y = self.s + self.gain * u
        if self._failing(t):
            if self.fail_mode == "raise":
                raise ValueError(f"probe output failure requested at t = {t:g}")
            if self.fail_mode == "nan":
                y = np.full(2, np.nan)
        n = np.random.default_rng([self.noise_seed, self.k]).normal() if self.noise else 0.0
        return {"s": self.s.copy(), "y": y, "n": np.array([n]), "clock": np.array([t]),
                "r": np.array([self.rate * t]), "echo": self.echo.copy()}

    def advance(self, t, h, inputs):
        if self.fail_mode == "step" and self._failing(t):
            raise RuntimeError(f"probe step failure requested at t = {t:g}")
        if self.fail_mode == "silent" and self._failing(t):
            raise AssertionError()     # an exception without a message
        if self.fail_mode == "base" and self._failing(t):
            raise SystemExit(3)        # not an Exception: escapes the adapter
        while self.fail_mode == "hang" and self._failing(t):
            time.sleep(0.01)
        self.s = self.s + h * inputs["u"]
        self.k += 1

    def get_state(self):
        return {"s": self.s.tolist(), "k": self.k}

    def set_state(self, state):
        self.s = np.array(state["s"], dtype=float)
        self.k = int(state["k"])


class Probe(ComponentSlave):
    """Test FMU for the co-simulation master (module docstring)."""
    description = "test probe: accumulators, feedthrough, noise, failure switch"
    PARAMETERS = (
        Param("gain", 1.0, "1", "feedthrough gain"),
        Param("fail_at", -1.0, "s", "time from which the FMU fails (< 0: never)"),
        Param("fail_mode", "raise", description="raise, nan, step, silent, base or hang", kind=str),
        Param("noise_seed", 0, description="seed of the noise output", kind=int),
        Param("noise", False, description="noise output on", kind=bool),
        Param("dt", 1.0, "s", "echoed on echo.dt (to test scenario bindings)"),
        Param("mission_start", 0.0, "s", "echoed on echo.mission_start"),
        Param("rate", 0.0, "m/s", "slope of the ramp output"),
        Param("s0", 0.0, "m", "initial value of both states"),
    )
    INPUTS = (Port("u", ("a", "b"), "m", "inputs (integrated per second)", 0.0),
              Port("force", ("v",), "N", "an input in newtons, not used", 0.0))
    OUTPUTS = (Port("s", ("a", "b"), "m", "accumulated states"),
               Port("y", ("a", "b"), "m", "s + gain u", depends_on=("u",)),
               Port("n", ("v",), "1", "seeded noise"),
               Port("clock", ("v",), "s", "time"),
               Port("r", ("v",), "m", "ramp rate t"),
               Port("echo", ("dt", "mission_start"), "s", "the parameters dt and mission_start"))

    @staticmethod
    def build(p):
        if p["fail_mode"] not in ("raise", "nan", "step", "silent", "base", "hang"):
            raise ValueError(f"fail_mode must be raise, nan, step, silent, base or hang, got {p['fail_mode']!r}")
        return ProbeModel(p["gain"], p["fail_at"], p["fail_mode"], p["noise_seed"], p["noise"],
                          p["rate"], [p["dt"], p["mission_start"]], p["s0"])
