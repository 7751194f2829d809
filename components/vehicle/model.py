"""The vehicle as a stepped component: BlueROV2 Heavy 3-DoF dynamics (paper eq.
`dynamic_equation`, eq. `nmpc_ode`) driven by the thrusters and the wave load, with its
sensors.

Ports (a contract with the FMU adapter; element order as listed)
    inputs  "mu"    = [surge, heave, pitch] generalised control (saturated to [-1, 1] here)
            "tau_E" = [X_E, Z_E, M_E] wave load (N, N, N m), eq. `wave_forces`
    outputs "eta"   = [x, depth, theta] true pose at t_k
            "nu"    = [u, w, q] true body velocity at t_k
            "y"     = [x, depth, theta, u, w, q] noisy measurement of the state at t_k

The outputs at t_k come from the state at t_k only (no feedthrough). ``advance`` integrates
[t_k, t_k + h] by RK4 (``n_substeps`` sub-steps) with mu and tau_E held. Hidden state: the
state vector and the step counter k. The sensor noise is a function of time (one draw per
``sample_time`` sample, components.vehicle.sensors), so any step size measures alike. A missing input port
reads as zeros (the FMI start value).
"""
from __future__ import annotations

import numpy as np

from .. import caches, checks, limits
from ..component import Component
from ..parameters import TABLE_II, BlueROV2
from . import dynamics, thrusters
from .compiled import NumericFunction
from .integrate import IntegrationError
from .sensors import SIGMA_DEFAULT, Sensors

X0_DEFAULT = (50.0, 8.0, 0.0, 0.0, 0.0, 0.0)
_ZERO3 = np.zeros(3)

_TRANSITIONS: dict = caches.shared({})


def numeric_transition(params: BlueROV2, n_substeps: int) -> NumericFunction:
    """A fresh fast caller of the compiled RK4 step (the compiled Function is shared)."""
    key = (params, n_substeps)
    function = _TRANSITIONS.get(key)
    if function is None:
        function = dynamics.transition_function(params, n_substeps)
        _TRANSITIONS[key] = function
    return NumericFunction(function)


class Vehicle(Component):
    """BlueROV2 Heavy in surge, heave and pitch with thrusters and noisy sensors."""

    def __init__(self, *, x0=X0_DEFAULT, n_substeps: int = 10, noise_seed: int = 0,
                 sigma=SIGMA_DEFAULT, sample_time: float = 0.1, params: BlueROV2 = TABLE_II):
        if not isinstance(params, BlueROV2):
            raise ValueError(f"params must be a BlueROV2, got {params!r}")
        self.params = params
        self.n_substeps = checks.integer("n_substeps", n_substeps, minimum=1, maximum=limits.SUBSTEPS)
        self.sensors = Sensors(sigma, noise_seed, sample_time)
        self._tau_max = thrusters.tau_max(params)
        self._step = numeric_transition(params, self.n_substeps)
        self._x = checks.finite("x0", x0, shape=(6,)).copy()
        self._k = 0

    # -- Component ------------------------------------------------------------------------
    def output(self, t, inputs=None):
        x = self._x
        return {"eta": x[:3].copy(), "nu": x[3:].copy(),
                "y": x + self.sensors.noise(self.sensors.sample_index(t))}

    def advance(self, t, h, inputs=None):
        inputs = {} if inputs is None else inputs
        h = checks.positive("h", h)
        mu = checks.port(inputs, "mu", 3, required=False)
        tau_E = checks.port(inputs, "tau_E", 3, required=False)
        tau = self._tau_max * np.clip(mu, -1.0, 1.0)
        (x_next,) = self._step(self._x, tau, tau_E, h)
        if not np.all(np.isfinite(x_next)):
            raise IntegrationError(
                f"vehicle state became non-finite integrating from t={t!r} over h={h!r}: "
                f"x={self._x.tolist()!r}, mu={mu.tolist()!r}, tau_E={tau_E.tolist()!r} "
                f"-> {x_next.tolist()!r}")
        self._x = x_next
        self._k += 1

    def get_state(self):
        return {"x": self._x.tolist(), "k": self._k}

    def set_state(self, state):
        try:
            x, k = state["x"], state["k"]
        except (KeyError, TypeError):
            raise ValueError(f"Vehicle state must have keys 'x' and 'k', got {state!r}") from None
        self._x = checks.finite("state.x", x, shape=(6,)).copy()
        self._k = checks.integer("state.k", k, minimum=0)

    # -- convenience ----------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The true state [x, depth, theta, u, w, q] at the current t_k (a copy)."""
        return self._x.copy()

    @property
    def k(self) -> int:
        """Number of steps taken (the index of the current sensor-noise draw)."""
        return self._k
