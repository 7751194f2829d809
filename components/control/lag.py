"""Compensation of a known exchange lag in the controllers (C-PD, FF, NMPC): ``lag_steps``.

Why
---
A Jacobi master (DNV's libcosim, or ``--algorithm jacobi`` here: ``orchestrator.master``)
reads every output at t_k before it sets any input, so each direct-feedthrough link of a
chain adds one step of lag. On this project's loop, at the controller's step t_k
(``advance``, the inputs set at t_k):

==================  ================================================  =======================
input               what it holds under Jacobi                        lag (steps)
==================  ================================================  =======================
x_hat               the EKF's update of its prior at t_k with y_{k-1}  1 (EKF feedthrough)
                    (the vehicle's y is a state output)
x_ref, horizon      the reference at t_k (a state output)             0
tau_pred            the DSWP's rows for t_k + j dt, at the pose of     0 in time (the pose
                    the estimate of t_{k-1}                           of the estimate: 2)
==================  ================================================  =======================

and the controller's own output (mu depends on its inputs) is read at t_{k+1}: the command
computed from the inputs of t_k acts over [t_{k+1}, t_{k+2}], one step late. (Gauss-Seidel
has neither lag: the EKF, the reference and the controller are read in that order at t_k
and mu_k acts over [t_k, t_{k+1}].) Counted from the moment the command starts to act, the
estimate is therefore 2 steps old (the master's docstring: "mu_k comes from the reference
of t_{k-1} and the estimate from the measurement y_{k-2}"), the reference and the preview
1 step.

What the option does
--------------------
``lag_steps`` = L >= 1 makes the controller a sampled controller with a one-step
computation delay that compensates the delay, as a real controller compensates its
computation time:

* at ``advance(t_k)`` it computes the command for [t_{k+1}, t_{k+2}] and holds it; its
  output is that held command (a state output; before the first step: the plain law on the
  current inputs). Under Jacobi this is exactly when the master reads it, so the controller
  adds no delay of its own; under Gauss-Seidel it adds the one step it compensates;
* the estimate is taken as the state L steps before the command starts to act and is
  predicted forward over those L steps with the vehicle's own model (the vehicle's compiled
  RK4 step, ``components.vehicle.model.numeric_transition``, ``n_substeps`` = 10 as the
  Vehicle FMU), using the L commands the controller itself sent over them (its own outputs,
  kept in a short history) and, for the FF and the NMPC, the predicted load it received at
  each of those steps (row 0 of tau_pred); without a known load (the C-PD; the FF and NMPC
  without a valid preview) the load is estimated from the estimates ("Unknown load" below);
* the reference is taken one step ahead: the NMPC shifts its horizon by one row (exact);
  the C-PD and the FF, which receive only the current point, extrapolate it linearly from
  the previous one (exact on the mission's straight legs, one step wrong at a corner);
* the FF's feed-forward and the NMPC's preview are taken one step ahead the same way: the
  NMPC uses rows 1..N of tau_pred (the DSWP must predict N rows, as it does); the FF, which
  receives row 0 only, extrapolates it linearly (2 tau_k - tau_{k-1}).

Two more things a Jacobi master does to these controllers, which the option also undoes:
the controller's output at t_{k+1} is computed with the same inputs as its last
``advance(t_k)``, so the C-PD's derivative e_k - e_{k-1} is identically zero (the C-PD and FF
under Jacobi run with no derivative action at all: their trajectories do not change with
K_d), and the NMPC solves a second time on those inputs after committing the first solve,
its delta-mu cost then measured from a command that was never applied. With the option the
derivative is taken between consecutive compensated errors and the NMPC solves once per
step, from the command actually applied.

So L = 2 compensates our Jacobi master (the estimate 1 step late at the controller's input,
the command 1 step late); L = 1 compensates only a computation delay of one step (under
Gauss-Seidel it turns the controller into one with a one-step delay and compensates it).
L = 0 (the default) is off: the controllers are bit-identical to the uncompensated ones.

Unknown load
------------
A prediction with the thrust alone is worse than none when the waves drive the vehicle: the
C-PD's thrust largely opposes the wave load, so the measured motion is the small net of the
two, and predicting with one of them doubles the error (measured, cpd_W1 under Jacobi with
zero load in the prediction: RMSE surge 0.36 m, heave 0.32 m, pitch 20 deg, control lost at
t = 456 s, against 0.27 m, 0.26 m, 11 deg uncompensated). Without a known load the predictor
therefore estimates it from the estimates themselves, as a disturbance observer: the load
that explains the last step from the previous estimate x_hat' to this one, i.e. the tau_u
for which the model's step from x_hat', with the command and known load of that step plus
tau_u, ends at the estimated velocity nu_hat (one Newton step on the step's sensitivity to
the load, by finite differences; about M (nu_hat - nu_model) / h, M the mass matrix with
added mass, less the drag's share within the step). That load refers to the step before
the first one predicted, so over the lag it is extrapolated linearly from its previous
value (tau_u + j (tau_u - tau_u') for the j-th step predicted, j = 1..L). In still water
and without noise tau_u is exactly zero. With it the compensated C-PD under Jacobi is
within 0-5 % of its Gauss-Seidel RMSE in W1-W3 (docs/fmi/jacobi.md). The FF and the
NMPC use the DSWP's load instead (adding the observer on top changed the FF's W1 RMSE by
1-4 %, not all for the better: surge +1.4 %, heave -1.4 %, pitch +4.4 %). The price is busier commands: the
estimate is a difference of noisy estimates, extrapolated (C-PD, W1: the RMS step-to-step
change of mu is 3.4-3.5 times Gauss-Seidel's in surge and heave, the mean thruster power
29 % higher).

When it is exact
----------------
With no waves (or a known load), no noise, an estimate equal to the true state L - 1 steps
late and the command applied one step late, the compensated loop reproduces the undelayed
loop (lag_steps = 0, no delays) exactly, step for step, provided (i) the predictor is the
plant's step (same model, parameters, sub-steps: both call the same compiled function on
the same numbers, so the prediction is bit-identical), (ii) the history holds the commands
actually applied (they are the controller's own, saturated as the vehicle saturates them),
(iii) the reference one step ahead is exact (NMPC: always; C-PD/FF: a constant or linear
reference), (iv) the loop was at rest in equilibrium before t_0 with zero commands (what
the history starts with), and (v) the controller's memory (the C-PD's derivative, the NMPC's
previous mu and warm start) is built from the compensated quantities, which then equal the
undelayed ones. ``tests/control/test_lag.py`` checks this in a plain loop, and that the
compensated loop tracks better than the uncompensated delayed one when the reference has
corners; ``tests/control/test_lag_cosim.py`` through the master and the FMUs (the NMPC fed
the vehicle's noise-free y under Jacobi, ``lag_steps = 1``: the Gauss-Seidel run exactly).

What it cannot do
-----------------
The EKF's output under Jacobi is its prior at t_k pulled towards y_{k-1} with the Kalman
gain (about 0.21 in x, 0.87 in depth, > 0.96 in pitch and the velocities at the defaults,
from the steady state of Q and R per state), not an
estimate of x_{k-1}: treating it as one over-predicts x by about (1 - 0.21) u h. The plant's
own lag (the WaveField's load computed from the pose of t_{k-1}) and the DSWP's preview at
an older pose are not the controller's to compensate.
"""
from __future__ import annotations

from typing import Any, Dict, List, Optional

import numpy as np

from .. import checks, limits
from ..parameters import BlueROV2
from ..vehicle import thrusters
from ..vehicle.model import numeric_transition

PREDICTOR_SUBSTEPS = 10
"""RK4 sub-steps of the lag predictor: the Vehicle FMU's default ``n_substeps``."""


def lag_steps(value) -> int:
    """``value`` as a lag (int >= 0), or a ValueError naming it."""
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"lag_steps must be an integer >= 0, got {value!r}")
    return checks.integer("lag_steps", value, minimum=0, maximum=limits.LAG_STEPS)


class LagPredictor:
    """The controller's memory over the lag: the last L + 1 (command, load) pairs, the
    previous estimate, reference point and load row, and the vehicle's step to predict with.

    ``observer``: add to the known load an estimate of the unknown one, the load that
    explains the last step of the estimates (module docstring, "Unknown load")."""

    def __init__(self, steps: int, dt: float, params: BlueROV2,
                 n_substeps: int = PREDICTOR_SUBSTEPS, observer: bool = True):
        self.steps = lag_steps(steps)
        if self.steps < 1:
            raise ValueError(f"LagPredictor needs lag_steps >= 1, got {steps!r}")
        self.dt = checks.positive("dt", dt)
        self.n_substeps = checks.integer("n_substeps", n_substeps, minimum=1, maximum=limits.SUBSTEPS)
        self.observer = bool(observer)
        self._tau_max = thrusters.tau_max(params)
        self._step = numeric_transition(params, self.n_substeps)
        self.reset()

    def reset(self) -> None:
        # The loop is taken to be at rest with zero commands before t_0.
        self.mu: List[np.ndarray] = [np.zeros(3) for _ in range(self.steps + 1)]
        self.tau: List[np.ndarray] = [np.zeros(3) for _ in range(self.steps + 1)]
        self.x_prev: Optional[np.ndarray] = None
        self.extra_prev: Optional[np.ndarray] = None
        self.ref_prev: Optional[np.ndarray] = None
        self.tau_prev: Optional[np.ndarray] = None

    def push(self, mu: np.ndarray, tau_E: np.ndarray) -> None:
        """The command applied over the step now starting, and the load predicted for it."""
        self.mu = self.mu[1:] + [np.array(mu, dtype=float)]
        self.tau = self.tau[1:] + [np.array(tau_E, dtype=float)]

    def _move(self, x, mu, tau_E):
        (x,) = self._step(x, self._tau_max * np.clip(mu, -1.0, 1.0), tau_E, self.dt)
        return x

    def unknown_load(self, x_hat: np.ndarray) -> np.ndarray:
        """The load, beyond the known one, that explains the step from the previous estimate
        to ``x_hat``: tau_u with nu(step(x_prev, mu, tau + tau_u)) = nu_hat, solved once
        with the step's sensitivity d nu_next / d tau (finite differences of 1 N, 1 N m; the
        step is nearly linear in the load). Zero without a previous estimate, and exactly
        zero when the model explains the step."""
        if self.x_prev is None:
            return np.zeros(3)
        mu, tau = self.mu[0], self.tau[0]
        base = self._move(self.x_prev, mu, tau)
        residual = np.asarray(x_hat, dtype=float)[3:] - base[3:]
        if not residual.any():
            return np.zeros(3)
        sensitivity = np.empty((3, 3))
        for j in range(3):
            probe = tau.copy()
            probe[j] += 1.0
            sensitivity[:, j] = self._move(self.x_prev, mu, probe)[3:] - base[3:]
        return np.linalg.solve(sensitivity, residual)

    def predict(self, x_hat: np.ndarray, observe: Optional[bool] = None) -> np.ndarray:
        """x_hat moved forward over the lag with the stored commands and known loads, with
        the vehicle's own step (thrust tau_max * sat(mu), as the vehicle applies it); x_hat
        becomes the previous estimate. With ``observe`` (default: ``observer``) the unknown
        load of :meth:`unknown_load` is added, extrapolated linearly from its previous value
        to each step of the lag (it refers to the step before the first one predicted)."""
        x = np.array(x_hat, dtype=float)
        observe = self.observer if observe is None else bool(observe)
        extra = self.unknown_load(x) if observe else None
        previous = self.extra_prev
        self.x_prev, self.extra_prev = x.copy(), extra
        for j, (mu, tau_E) in enumerate(zip(self.mu[1:], self.tau[1:])):
            if extra is not None:
                slope = 0.0 if previous is None else (j + 1) * (extra - previous)
                tau_E = tau_E + (extra + slope)
            x = self._move(x, mu, tau_E)
        return x

    def ahead(self, value: np.ndarray, previous: Optional[np.ndarray]) -> np.ndarray:
        """One step ahead by linear extrapolation from the previous value (itself if none)."""
        if previous is None:
            return np.array(value, dtype=float)
        return 2.0 * value - previous

    # -- state -----------------------------------------------------------------------------
    def get_state(self) -> Dict[str, Any]:
        return {"mu": [m.tolist() for m in self.mu], "tau": [t.tolist() for t in self.tau],
                "x_prev": None if self.x_prev is None else self.x_prev.tolist(),
                "extra_prev": None if self.extra_prev is None else self.extra_prev.tolist(),
                "ref_prev": None if self.ref_prev is None else self.ref_prev.tolist(),
                "tau_prev": None if self.tau_prev is None else self.tau_prev.tolist()}

    def set_state(self, state: Dict[str, Any]) -> None:
        keys = ("mu", "tau", "x_prev", "extra_prev", "ref_prev", "tau_prev")
        if not isinstance(state, dict) or set(state) != set(keys):
            raise ValueError(f"lag state must have exactly the keys {keys}, got {state!r}")
        mu = checks.finite("lag.mu", state["mu"], shape=(self.steps + 1, 3))
        tau = checks.finite("lag.tau", state["tau"], shape=(self.steps + 1, 3))
        self.x_prev = (None if state["x_prev"] is None
                       else checks.finite("lag.x_prev", state["x_prev"], shape=(6,)).copy())
        self.extra_prev = (None if state["extra_prev"] is None
                           else checks.finite("lag.extra_prev", state["extra_prev"], shape=(3,)).copy())
        self.mu = [row.copy() for row in mu]
        self.tau = [row.copy() for row in tau]
        self.ref_prev = (None if state["ref_prev"] is None
                         else checks.finite("lag.ref_prev", state["ref_prev"], shape=(3,)).copy())
        self.tau_prev = (None if state["tau_prev"] is None
                         else checks.finite("lag.tau_prev", state["tau_prev"], shape=(3,)).copy())
