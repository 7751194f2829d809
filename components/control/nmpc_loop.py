"""A minimal in-process closed loop for controller experiments: the vehicle, a controller
(NMPC or C-PD), the square-mission reference and a disturbance with an optional preview of
it, stepped as the Gauss-Seidel master does (docs/architecture.md, "Sampling"): at t_k the controller
reads x_hat_k, the reference horizon and the preview and gives mu_k; the vehicle then
integrates [t_k, t_k + h] with mu_k and tau_E(t_k) held.

The state estimate is the vehicle's true state (no sensors, no EKF): the loop isolates the
controller. It serves the NMPC tests and ``benchmarks/bench_nmpc.py``; the co-simulation of
the whole system is the master's (``orchestrator``).

``exchange="jacobi"`` steps the loop as a Jacobi master does instead: the controller's
output at t_k is read with the inputs it was given at t_{k-1} (at t_0 with those of t_0),
and ``estimate_delay`` = d makes the estimate the true state of t_{k-d} (the state x0 for
k < d: the vehicle taken to be at rest there before t_0). d = 1 with Jacobi is what the
master's Jacobi delivers through the EKF (``components.control.lag``).

Disturbance and preview are callables, so that a test can give a known load directly:

* ``disturbance(t, x) -> tau_E`` (3,): the load the vehicle feels at t in state x;
* ``preview(t, x_hat) -> rows`` (M + 1, 3): the predicted load at t + k dt, k = 0..M, as
  the DSWP predictor's ``tau_pred`` (None: no preview, ``preview_valid`` = 0).

:func:`wave_disturbance` and :func:`wave_preview` build them from a
``components.waves.field.WaveField``: the true load at the true pose, and the load the
same sea puts on a vehicle held at its current estimated pose over the horizon (a
prediction without prediction error, the best a DSWP predictor can give).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional

import numpy as np

from .. import checks
from ..component import Component
from ..reference.square import SquareMission
from ..vehicle.model import X0_DEFAULT, Vehicle
from ..waves import loads

Disturbance = Callable[[float, np.ndarray], np.ndarray]
Preview = Callable[[float, np.ndarray], np.ndarray]


@dataclass
class LoopResult:
    """Per communication point t_0..t_n: time, true state, reference, control and every
    controller output (rows), n + 1 rows each."""

    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    mu: np.ndarray
    outputs: Dict[str, np.ndarray] = field(default_factory=dict)

    def error(self, start: float = -np.inf) -> np.ndarray:
        """Pose error eta - x_ref over t >= start, shape (rows, 3)."""
        mask = self.t >= start - 1e-9
        return (self.x[:, :3] - self.x_ref)[mask]

    def rmse(self, start: float = -np.inf) -> np.ndarray:
        """RMSE of [x, depth, theta] over t >= start."""
        return np.sqrt(np.mean(self.error(start) ** 2, axis=0))


def zero_disturbance(t: float, x: np.ndarray) -> np.ndarray:
    return np.zeros(3)


def constant(load) -> Disturbance:
    """A constant load [X, Z, M] on the vehicle (its preview: :func:`constant_preview`)."""
    load = checks.finite("load", load, shape=(3,)).copy()

    def disturbance(t, x):
        return load.copy()
    return disturbance


def constant_preview(load, rows: int) -> Preview:
    """The preview of a constant load: ``rows`` identical rows."""
    load = checks.finite("load", load, shape=(3,)).copy()
    table = np.tile(load, (checks.integer("rows", rows, minimum=1), 1))

    def preview(t, x_hat):
        return table
    return preview


def wave_disturbance(wave_field) -> Disturbance:
    """The wave load of ``wave_field`` (a ``WaveField``) at the true pose and velocity."""
    def disturbance(t, x):
        return wave_field.output(t, {"eta": x[:3], "nu": x[3:]})["tau_E"]
    return disturbance


def wave_preview(wave_field, rows: int, dt: float = 0.1) -> Preview:
    """The load of the same sea at the estimated pose, held, at t + k dt, k = 0..rows-1
    (eq. `wave_forces` with the field's own settings; absolute particle velocity)."""
    rows = checks.integer("rows", rows, minimum=1)
    offsets = np.arange(rows) * dt

    def preview(t, x_hat):
        return loads.wave_loads(wave_field.waves, x_hat[0], x_hat[1], x_hat[2], t + offsets,
                                wave_field.params, wave_field.n_strips)
    return preview


def run(controller: Component, mission: SquareMission, n_steps: int, *, t0: float = 0.0,
        h: float = 0.1, x0=X0_DEFAULT, disturbance: Disturbance = zero_disturbance,
        preview: Optional[Preview] = None, vehicle: Optional[Vehicle] = None,
        exchange: str = "gauss-seidel", estimate_delay: int = 0) -> LoopResult:
    """Step the loop ``n_steps`` times from t0 (module docstring) and return n + 1 rows."""
    n_steps = checks.integer("n_steps", n_steps, minimum=0)
    estimate_delay = checks.integer("estimate_delay", estimate_delay, minimum=0)
    if exchange not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"exchange must be 'gauss-seidel' or 'jacobi', got {exchange!r}")
    if vehicle is None:
        vehicle = Vehicle(x0=x0, sigma=np.zeros(6))
    rows: Dict[str, List[np.ndarray]] = {}
    ts, xs, refs, mus = [], [], [], []
    held = None
    for k in range(n_steps + 1):
        t = t0 + k * h
        x = vehicle.state
        xs.append(x)
        x_hat = xs[k - estimate_delay] if k >= estimate_delay else xs[0]
        horizon = mission.horizon(t)
        inputs = {"x_hat": x_hat, "x_ref": horizon[0], "x_ref_horizon": horizon.ravel()}
        if preview is not None:
            inputs["tau_pred"] = np.ravel(preview(t, x_hat))
            inputs["preview_valid"] = np.array([1.0])
        out = controller.output(t, held if exchange == "jacobi" and held is not None else inputs)
        for name, value in out.items():
            rows.setdefault(name, []).append(np.asarray(value, dtype=float).copy())
        ts.append(t)
        refs.append(horizon[0])
        mus.append(out["mu"])
        if k == n_steps:
            break
        tau_E = disturbance(t, x)
        controller.advance(t, h, inputs)
        held = inputs
        vehicle.advance(t, h, {"mu": out["mu"], "tau_E": tau_E})
    return LoopResult(np.array(ts), np.array(xs), np.array(refs), np.array(mus),
                      {k: np.array(v) for k, v in rows.items()})


def w1_top_leg(controller: Component, n_steps: int, t0: float = 300.0) -> LoopResult:
    """``controller`` in the W1 sea (wave seed 1) from the square mission's point at t0 (the
    top leg's start by default), the field's own load as preview: the closed loop in which
    the benchmarks record the NMPC's problems (``benchmarks/floors.py``, ``bench_rti.py``)."""
    from ..waves.field import WaveField
    field = WaveField(sea_state="W1", wave_seed=1)
    mission = SquareMission(horizon=50)
    x0 = np.concatenate([mission.reference(t0), np.zeros(3)])
    return run(controller, mission, n_steps, t0=t0, x0=x0, disturbance=wave_disturbance(field),
               preview=wave_preview(field, 51))
