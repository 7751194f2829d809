"""Nonlinear model predictive control with wave-disturbance preview (paper, Section "NMPC
Formulation": eq. `nmpc_ode`, the cost eq. `nmpc_cost_function`, the optimal control problem,
direct multiple shooting, IPOPT).

Every step t_k the controller solves the problem of ``components.control.nmpc_ocp`` from the
state estimate x_hat (EKF) over N steps of dt = 0.1 s, with the reference over the horizon
(Reference FMU) and the predicted wave load tau_E over the horizon (DSWP predictor) as
parameters, and applies the first control mu_0 (receding horizon). The model inside is the
vehicle's own symbolic right-hand side ``components.vehicle.dynamics.rhs`` and
``integrate.rk4_step``; the problem and its solver are built once per configuration.

Defaults: the paper's N = 20, P = Q = diag(250, 250, 250) on [x, depth, theta], R = diag(1, 1,
1) on mu and on delta-mu, |mu| <= 1, IPOPT with the exact Hessian; the terminal set is a soft
disc of radius 0.5 m about the reference position with penalty 1e3 per m^2 (``nmpc_ocp``
docstring: why soft, and why this penalty). ``solver="sqpmethod"`` selects CasADi's SQP
method with a QP solver (default qrqp) and the Gauss-Newton Hessian (convex QPs), the fast
option; use it with ``RETUNED_WEIGHTS`` (with the paper's weights the swinging pitch makes
its problems hard: hundreds of fallbacks per run, in-process measurement).
``solver="rti"`` is the real-time iteration of ``components.control.nmpc_rti``: one
Gauss-Newton SQP step per sample on the same problem, the QP condensed to the controls and
solved by DAQP from the last active set, its preparation in ``advance`` (after the control is
applied) and only the QP's feedback in ``output`` (with the load's velocity Jacobian, whose
next value the preparation cannot know, the whole step in ``output``: ``nmpc_rti``,
"Preparation and feedback"); ``solver="sqp"`` iterates the same step
to convergence (its first control equals IPOPT's to 1e-6 relative, ``benchmarks/bench_rti.py``).
The soft state set X (``pitch_max``, ``pitch_rate_max``, ``soft_weight``; ``nmpc_ocp``) is
available with every solver; ``ROBUST`` is the configuration beyond the paper that uses it.

Robust configuration (``ROBUST``, ``scenarios/nmpc_robust_W*.toml``; docs/choices.md)
    The RTI with weights from Bryson's rule, 1 / e_max^2 per component for its largest
    acceptable value e_max (``bryson``, ``ROBUST_LARGEST``): 5 cm of position error in x and
    depth, 1 deg of pitch error, |mu| = 1 of control and of its change per step (the paper's
    R = R_delta = diag(1)); and the state set X the paper states but does not give, as soft
    bounds |theta| <= 10 deg and |q| <= 30 deg/s over the horizon with the exact penalty
    1e4 per rad (and rad/s) and stage: inside the hull's small-attitude region, where the
    thrusters' surge and heave axes are what the model's B_mu says. Each RTI step is
    shortened until the merit function decreases (``line_search``; ``nmpc_rti``, "Line
    search").

Weights (measured: the scenarios ``scenarios/nmpc_*.toml``, 600 s, wave seed 1, noise
seed 2, DSWP preview, IPOPT; errors over the 300 s mission; pitch in degrees)
    The paper's diag(250, 250, 250) prices 1 rad of pitch like 1 m of position, so pitch is
    cheap, and Table II makes it useful: tilting the hull points the surge and heave
    thrusters' combined box |mu| <= 1 along the wave load (more earth-frame thrust than
    either axis alone), and the surge-pitch inertia coupling X_qdot moves pitch with every
    surge force. The NMPC with the paper's weights therefore gives up attitude to hold
    position: pitch swings of 66-99 deg, W3 past vertical (lost control,
    ``orchestrator.outcome.loss_of_control``). ``RETUNED_WEIGHTS`` weight pitch 200 times more,
    Q = P = diag(250, 250, 5e4) (Bryson's rule: 4.5 mrad of pitch priced like 6.3 cm of
    position; on the still-water square and a known load the pitch stays within 0.1 deg):

    ==========  ================  ==================  ==================  ==============
    sea state   weights           surge RMSE / max m  heave RMSE / max m  pitch RMSE/max
    ==========  ================  ==================  ==================  ==============
    W1          paper             0.093 / 1.00        0.069 / 0.58        5.9 / 69
    W1          retuned           0.093 / 1.03        0.081 / 0.82        0.46 / 1.7
    W1          paper, no preview 0.192 / 1.28        0.181 / 1.43        2.9 / 28
    W2          paper             0.093 / 0.73        0.088 / 0.81        5.6 / 67
    W2          retuned           0.104 / 0.83        0.103 / 0.85        0.47 / 1.6
    W2          paper, no preview 0.259 / 1.60        0.221 / 1.42        3.4 / 27
    W3          paper             0.109 / 0.96        0.119 / 0.95        8.3 / 99 (lost)
    W3          retuned           0.130 / 0.82        0.144 / 1.12        0.46 / 1.6
    W3          paper, no preview 0.308 / 1.78        0.282 / 1.73        4.6 / 38
    ==========  ================  ==================  ==================  ==============

    (C-PD, same seeds: surge RMSE 0.24 / 0.29 / 0.37 m, heave 0.22 / 0.25 / 0.29 m, pitch
    6.2 / 6.2 / 9.1 deg in W1 / W2 / W3.) The retuned weights cost 0-21 % of position RMSE
    and buy a 12-18 times smaller pitch RMSE and a 40-60 times smaller maximum; they also
    give the solver easier problems (at most 13-17 IPOPT iterations against 62-87). Without
    the preview the NMPC keeps only a fifth to a third of its advantage over the C-PD.

Preview
    ``preview_valid`` >= 0.5 (the DSWP says the whole horizon lies inside its predictable
    window and its record is full) and ``use_preview``: tau_E,k = tau_pred[k], k = 0..N-1.
    Otherwise the controller runs without preview, tau_E = 0 over the horizon, and says so
    (``preview_used`` = 0).
Load and the plan's velocity (``load_velocity``)
    The predicted load is evaluated at the estimate's velocity nu_hat (``components.dswp``),
    but with the relative physics terms (``components.waves.physics``: Munk and drag on
    nu - nu_p) the load depends on the vehicle's own velocity, which the plan changes.
    "linearised" (default): stage k's load is tau_pred[k] + J_k (nu_k - nu_hat) with
    J_k = ``dtau_dnu[k]`` and nu_k the plan's velocity at the stage's start (``nmpc_ocp``):
    the model then has the relative Munk moment and drag of its own plan, as the plant has.
    "held": tau_pred[k] as given, the correction frozen at nu_hat over the horizon. With the
    paper's absolute forms dtau_dnu = 0, and a zero dtau_dnu is solved as the held problem
    (the same problem without the Jacobian's parameters: the same controls, tested, at the
    held problem's cost).
Warm start
    From the previous solution shifted by one step (the last stage repeated), primal and dual:
    the bound and constraint multipliers are shifted the same way and the terminal slack's
    bound multiplier is kept (IPOPT's warm_start_init_point with small bound pushes,
    ``nmpc_ocp``). It matters for IPOPT: on the still-water square it needs 3 iterations per
    step (median) warm-started so, 6 with the multipliers reset. The state trajectory of the
    guess starts at the new x_hat. The first solve starts from x_hat held and mu = 0.
Fallback (counted in ``stats.fallbacks``)
    A solve that does not succeed (iteration limit, infeasible, any other solver failure, a
    non-finite result; or, with ``time_limit_action="fallback"``, a solve slower than
    ``time_limit``) is not applied. The controller applies the last successful plan shifted
    to the current step, mu = U*_j[k - j] for the plan U* of step j, while k - j < N
    (``stats.fallback`` = 1); once that plan is used up, the cascaded PD controller
    (``components.control.cpd``, eq. `PIDcontrol`, the "previous" gain set, which it has
    always used, so NMPC results do not move with the C-PD's defaults) on x_hat and the reference
    at t_k (``stats.fallback`` = 2). The C-PD is stepped every step, so its derivative memory
    is current when it takes over. The next solve is warm-started from the last good plan
    shifted further.
Time limit
    ``time_limit`` > 0 compares each solve's wall time with the limit: an overrun is counted
    (``stats.overruns``). With ``time_limit_action="count"`` (default) nothing else happens,
    so that the same inputs always give the same controls (wall time must never feed back:
    a run is reproducible from its seeds). ``"fallback"`` treats an overrun as a failed
    solve (real-time behaviour; results then depend on the machine). ``time_limit = 0`` (the
    default) disables the check. ``timing=False`` reports ``stats.solve_time`` = 0, so that
    every output is reproducible bit for bit (the FMU contract tests use it).

Ports (a contract with the FMU adapter; element order as listed)
    inputs  "x_hat"          [x, depth, theta, u, w, q] state estimate at t_k
            "x_ref_horizon"  rows k = 0..M (M >= N) of [x, depth, theta], the reference at
                             t_k + k dt, flattened row-major
            "tau_pred"       rows k = 0..M (M >= N - 1) of [X, Z, M], the predicted wave load
                             at t_k + k dt (optional: zero if absent)
            "dtau_dnu"       rows k = 0..M of d tau_pred[k] / d nu (9 values: rows [X, Z, M],
                             columns [u, w, q], row-major; optional: zero if absent)
            "preview_valid"  [1.0 | 0.0] (optional: 0.0 if absent)
    outputs "mu"             [surge, heave, pitch] generalised control applied over
                             [t_k, t_k + dt), in [-1, 1]
            "eta_end"        [x, depth, theta] predicted pose at t_k + N dt of the plan
                             applied (the estimate's pose under a C-PD fallback: no plan)
            "preview_used"   [1.0 | 0.0]
            "stats"          [solve_time (s, wall clock of this step's solve), iterations,
                             status (``nmpc_ocp`` codes: 0 solved, 1 iteration limit,
                             2 infeasible, 3 solver failure, 4 time limit exceeded),
                             fallback (0 none, 1 shifted plan, 2 C-PD), fallbacks (count so
                             far, this step included), overruns (count so far)]
    Every output depends on every input at t_k (direct feedthrough: the solve).

Lag compensation (``lag_steps``, default 0: off; ``components.control.lag``)
    The estimate is ``lag_steps`` steps old when the command computed from it acts: it
    reaches the controller ``lag_steps - 1`` steps late and the command is applied one step
    late (a Jacobi master: ``lag_steps = 2``). At ``advance(t_k)`` the NMPC
    solves for the command over [t_{k+1}, t_{k+2}] and holds its outputs (``output`` returns
    them; before the first step it solves on the current inputs as without the option): the
    problem starts from the estimate predicted over ``lag_steps`` steps with the vehicle's
    model, the NMPC's own past commands and, for each of those steps, row 0 of the
    tau_pred it was given then (without the preview: the load that explains the last step
    of the estimates, ``components.control.lag``); the reference and the preview
    are taken one row later (rows 1..N + 1 of x_ref_horizon, 1..N of tau_pred and dtau_dnu: the inputs
    must carry N + 2 and N + 1 rows, as the FMU's horizon ports do for N < HORIZON_MAX). The
    previous mu of the delta-mu cost is the command applied over [t_k, t_{k+1}], and the
    fallbacks run on the predicted estimate. One solve per step (under Jacobi the
    uncompensated NMPC solves twice: its output is read with the inputs of its last step).

``output`` is side-effect free: it solves (or returns the cached solve of the same inputs and
hidden state) and stores nothing the next step depends on; ``advance`` commits that solve.
Hidden state (``get_state``): the warm start (primal, multipliers), the last good plan and
its age, the previously applied mu, the counters and the C-PD's state. The solve is a
deterministic function of the hidden state and the inputs, so a restored controller
continues bit-identically (except the wall-clock ``stats.solve_time``).
"""
from __future__ import annotations

import dataclasses
import warnings
from typing import Any, Dict, Optional

import numpy as np

from .. import checks
from ..component import Component
from ..parameters import TABLE_II, BlueROV2
from . import nmpc_ocp, nmpc_rti
from .cpd import PREVIOUS_GAINS, CascadedPD
from .lag import LagPredictor, lag_steps as _lag_steps
from .nmpc_ocp import NP, NU, NX, OcpConfig

PAPER_WEIGHTS = {"Q": (250.0, 250.0, 250.0), "P": (250.0, 250.0, 250.0),
                 "R": (1.0, 1.0, 1.0), "R_delta": (1.0, 1.0, 1.0)}
RETUNED_WEIGHTS = {"Q": (250.0, 250.0, 5.0e4), "P": (250.0, 250.0, 5.0e4),
                   "R": (1.0, 1.0, 1.0), "R_delta": (1.0, 1.0, 1.0)}
"""Pitch weighted 200 times the paper's (module docstring, "Weights")."""


def bryson(largest) -> tuple:
    """Bryson's rule: the weight 1 / e_max^2 of each component whose largest acceptable value
    is e_max (the paper's weights were "tuned heuristically using Bryson's rule")."""
    e = checks.finite("largest acceptable errors", largest)
    if np.any(e <= 0.0):
        raise ValueError(f"largest acceptable errors must be > 0, got {e.tolist()!r}")
    return tuple(float(w) for w in (1.0 / e) ** 2)


ROBUST_LARGEST = {"pose": (0.05, 0.05, np.radians(1.0)), "mu": (1.0, 1.0, 1.0), "delta_mu": (1.0, 1.0, 1.0)}
"""The largest acceptable errors of the robust configuration: x, depth (m), theta (rad); mu and
its change per step (module docstring, "Robust configuration")."""
ROBUST = {"solver": "rti", "Q": bryson(ROBUST_LARGEST["pose"]), "P": bryson(ROBUST_LARGEST["pose"]),
          "R": bryson(ROBUST_LARGEST["mu"]), "R_delta": bryson(ROBUST_LARGEST["delta_mu"]),
          "pitch_max": float(np.radians(10.0)), "pitch_rate_max": float(np.radians(30.0)), "soft_weight": 1.0e4,
          "line_search": True}
"""The robust configuration's NMPC parameters (``scenarios/nmpc_robust_W*.toml`` carry them)."""
TIME_LIMIT_ACTIONS = ("count", "fallback")
LOAD_VELOCITY = ("linearised", "held")
STATS_LABELS = ("solve_time", "iterations", "status", "fallback", "fallbacks", "overruns")
# Decisions kept per communication point (distinct sets of inputs; the oldest goes first).
DECISIONS_KEPT = 8
FALLBACK_NONE, FALLBACK_PLAN, FALLBACK_CPD = 0, 1, 2

# Solver defaults. IPOPT as in the paper (exact Hessian; its tolerance is on its own scaled
# problem). The SQP method with the Gauss-Newton Hessian converges linearly, and its
# tolerances are on the unscaled KKT residuals: tol (primal, the shooting gaps) 1e-6; tol_du
# (stationarity, whose scale is the weights times the errors, O(10-100)) 0.1, at which the
# applied control differs from a tight IPOPT solution by < 1e-3. When the waves overpower the
# thrusters Gauss-Newton needs tens of iterations (large multipliers times the neglected
# curvature of the dynamics): max_iter = 100 bounds a solve to ~50 ms, inside the 100 ms
# step, and a solve still unconverged then is a fallback.
# The real-time iteration and the converged SQP of ``nmpc_rti``: tol bounds the shooting gaps
# and tol_du the last step (infinity norms; ``nmpc_rti`` docstring, "SQP"), tight enough that
# the converged SQP's first control equals a tight IPOPT solution's to 1e-6 relative
# (benchmarks/bench_rti.py); the RTI takes one step per sample (its first solve converges).
SOLVER_DEFAULTS = {
    "ipopt": {"hessian": "exact", "max_iter": 100, "tol": 1e-6, "tol_du": 1e-6},
    "sqpmethod": {"hessian": "gauss-newton", "max_iter": 100, "tol": 1e-6, "tol_du": 1e-1},
    "rti": {"hessian": "gauss-newton", "max_iter": 1, "tol": 1e-8, "tol_du": 1e-8},
    "sqp": {"hessian": "gauss-newton", "max_iter": 50, "tol": 1e-8, "tol_du": 1e-8},
}


def _vector(inputs, name: str, size: Optional[int] = None, minimum: int = 0,
            required: bool = True, width: int = 3) -> Optional[np.ndarray]:
    if inputs is None or name not in inputs:
        if required:
            raise ValueError(f"input port {name!r} is missing")
        return None
    arr = checks.finite(name, np.ravel(np.asarray(inputs[name], dtype=float)))
    if size is not None and arr.shape != (size,):
        raise ValueError(f"{name} must have {size} elements, got shape {arr.shape}: {arr.tolist()!r}")
    if size is None and (arr.size % width or arr.size < minimum):
        raise ValueError(f"{name} must hold rows of {width} values, at least {minimum // width} rows, got "
                         f"{arr.size} values")
    return arr


class Decision:
    """What the controller does at t_k for given inputs and hidden state (one solve)."""

    __slots__ = ("mu", "eta_end", "preview_used", "solution", "status", "fallback",
                 "overrun", "solve_time", "iterations", "x_hat", "ref_now", "tables")

    def outputs(self, fallbacks: int, overruns: int) -> Dict[str, np.ndarray]:
        failed = self.fallback != FALLBACK_NONE
        return {
            "mu": self.mu.copy(),
            "eta_end": self.eta_end.copy(),
            "preview_used": np.array([1.0 if self.preview_used else 0.0]),
            "stats": np.array([self.solve_time, float(self.iterations), float(self.status),
                               float(self.fallback), float(fallbacks + failed),
                               float(overruns + self.overrun)]),
        }


class NMPC(Component):
    """NMPC with disturbance preview (module docstring; the problem: ``nmpc_ocp``).

    Weights are per-DoF diagonals (surge/x, heave/depth, pitch/theta). ``hessian``,
    ``max_iter``, ``tol``: None takes :data:`SOLVER_DEFAULTS` of the solver. ``codegen``:
    evaluate the NLP as compiled C (``nmpc_ocp`` docstring, "Evaluation"). ``max_horizon``:
    the number of horizon rows the inputs will carry beyond row 0 (N must not exceed it).
    """

    def __init__(self, *, N: int = 20, dt: float = 0.1,
                 Q=PAPER_WEIGHTS["Q"], P=PAPER_WEIGHTS["P"], R=PAPER_WEIGHTS["R"],
                 R_delta=PAPER_WEIGHTS["R_delta"],
                 terminal: str = "soft", terminal_radius: float = 0.5,
                 terminal_weight: float = 1.0e3,
                 solver: str = "ipopt", qp_solver: str = "qrqp", hessian: Optional[str] = None,
                 max_iter: Optional[int] = None, tol: Optional[float] = None,
                 tol_du: Optional[float] = None,
                 n_substeps: int = 1, codegen: bool = True, use_preview: bool = True,
                 time_limit: float = 0.0, time_limit_action: str = "count",
                 timing: bool = True, max_horizon: Optional[int] = None, params: BlueROV2 = TABLE_II,
                 lag_steps: int = 0, load_velocity: str = "linearised",
                 pitch_max: float = 0.0, pitch_rate_max: float = 0.0, soft_weight: float = 1.0e3,
                 line_search: bool = False):
        if solver not in SOLVER_DEFAULTS:
            raise ValueError(f"solver must be one of {tuple(SOLVER_DEFAULTS)}, got {solver!r}")
        if load_velocity not in LOAD_VELOCITY:
            raise ValueError(f"load_velocity must be one of {LOAD_VELOCITY}, got {load_velocity!r}")
        d = SOLVER_DEFAULTS[solver]
        self.config = OcpConfig(
            N=checks.integer("N", N, minimum=1), dt=checks.positive("dt", dt),
            Q=tuple(checks.finite("Q", Q, shape=(3,))), P=tuple(checks.finite("P", P, shape=(3,))),
            R=tuple(checks.finite("R", R, shape=(3,))),
            R_delta=tuple(checks.finite("R_delta", R_delta, shape=(3,))),
            terminal=terminal, terminal_radius=terminal_radius, terminal_weight=terminal_weight,
            solver=solver, qp_solver=qp_solver,
            hessian=d["hessian"] if hessian is None else hessian,
            max_iter=d["max_iter"] if max_iter is None else max_iter,
            tol=d["tol"] if tol is None else tol,
            tol_du=d["tol_du"] if tol_du is None else tol_du,
            n_substeps=n_substeps, codegen=codegen, load_velocity=load_velocity == "linearised",
            pitch_max=pitch_max, pitch_rate_max=pitch_rate_max, soft_weight=soft_weight,
            line_search=line_search, params=params)
        if max_horizon is not None:
            max_horizon = checks.integer("max_horizon", max_horizon, minimum=1)
            if self.config.N > max_horizon:
                raise ValueError(f"N must be <= {max_horizon} (the horizon rows of the inputs), "
                                 f"got {self.config.N!r}")
        for name, flag in (("use_preview", use_preview), ("timing", timing)):
            if not isinstance(flag, (bool, np.bool_)):
                raise ValueError(f"{name} must be True or False, got {flag!r}")
        self.use_preview = bool(use_preview)
        self.timing = bool(timing)
        self.time_limit = checks.non_negative("time_limit", time_limit)
        if time_limit_action not in TIME_LIMIT_ACTIONS:
            raise ValueError(f"time_limit_action must be one of {TIME_LIMIT_ACTIONS}, got "
                             f"{time_limit_action!r}")
        self.time_limit_action = time_limit_action
        # The held problem, and with load_velocity the linearised one beside it: a zero
        # dtau_dnu (the paper's physics, or no preview) solves the held problem, the same
        # problem without the Jacobian's parameters and terms, so those runs neither pay
        # for it nor change (the two have the same variables, so the warm start carries over).
        self.rti = self.config.solver in nmpc_ocp.QP_ENGINE_SOLVERS
        if self.rti:
            # One solver for both: it takes the load's Jacobian per step (``nmpc_rti``), and
            # keeps this controller's QP workspace and prepared QP.
            self.ocp = nmpc_rti.RtiSolver(nmpc_rti.rti_ocp(self.config))
            self._ocp_linearised = None
        else:
            self.ocp = nmpc_ocp.tracking_ocp(dataclasses.replace(self.config, load_velocity=False))
            self._ocp_linearised = (nmpc_ocp.tracking_ocp(self.config) if self.config.load_velocity
                                    else None)
        for ocp in (self.ocp, self._ocp_linearised):
            if ocp is not None and ocp.codegen_error:
                # Every instance says so (the problem is shared per process, built once).
                warnings.warn(f"NMPC: the NLP runs in CasADi's virtual machine (slower): "
                              f"{ocp.codegen_error}", RuntimeWarning, stacklevel=2)
        self.layout = self.ocp.layout
        self.N = self.config.N
        self.dt = self.config.dt
        self.params = params
        self.cpd = CascadedPD(dt=self.dt, params=params, **PREVIOUS_GAINS)
        self.lag_steps = _lag_steps(lag_steps)
        if self.lag_steps and max_horizon is not None and self.config.N + 1 > max_horizon:
            raise ValueError(f"with lag_steps > 0 the reference is read one row later: N must be "
                             f"<= {max_horizon - 1}, got {self.config.N!r}")
        self._lag = LagPredictor(self.lag_steps, self.dt, params) if self.lag_steps else None
        self._reset()

    # -- hidden state -----------------------------------------------------------------------
    def _reset(self) -> None:
        c = self.config
        self._w: Optional[np.ndarray] = None          # warm start (None: cold)
        self._lam_x = np.zeros(c.n_w)
        self._lam_g = np.zeros(c.n_g)
        self._plan: Optional[np.ndarray] = None       # last good solution w
        self._plan_age = 0                            # steps since it was computed
        self._mu_prev = np.zeros(NU)
        self._fallbacks = 0
        self._overruns = 0
        self._generation = 0
        # The decisions made since the last step or restored state, per set of inputs: a
        # master that goes back to inputs it has read with (an iterating one), and the step on
        # inputs the outputs were read with, reuse them (one solve per communication point
        # and set of inputs, in any order of get, set and step).
        self._decisions: Dict[tuple, Decision] = {}
        self._held: Optional[Dict[str, np.ndarray]] = None   # lag mode: the outputs held
        self._predicted = None        # RTI: the next problem's parameters, prepared for
        if self.rti:
            self.ocp.discard_preparation()
        if self._lag is not None:
            self._lag.reset()

    def get_state(self) -> Dict[str, Any]:
        return {
            "w": None if self._w is None else self._w.tolist(),
            "lam_x": self._lam_x.tolist(), "lam_g": self._lam_g.tolist(),
            "plan": None if self._plan is None else self._plan.tolist(),
            "plan_age": self._plan_age, "mu_prev": self._mu_prev.tolist(),
            "fallbacks": self._fallbacks, "overruns": self._overruns,
            "cpd": self.cpd.get_state(),
            **({} if not self.rti else {"rti": None if self._predicted is None else {
                k: None if v is None else v.tolist() for k, v in self._predicted.items()}}),
            **({} if self._lag is None else {"lag": {
                "predictor": self._lag.get_state(),
                "held": None if self._held is None else {k: v.tolist() for k, v in self._held.items()}}}),
        }

    def set_state(self, state: Dict[str, Any]) -> None:
        keys = ("w", "lam_x", "lam_g", "plan", "plan_age", "mu_prev", "fallbacks", "overruns", "cpd")
        if self.rti:
            keys += ("rti",)
        if self._lag is not None:
            keys += ("lag",)
        if not isinstance(state, dict) or set(state) != set(keys):
            raise ValueError(f"NMPC state must have exactly the keys {keys}, got {state!r}")
        c = self.config
        w = None if state["w"] is None else checks.finite("state.w", state["w"], shape=(c.n_w,)).copy()
        plan = None if state["plan"] is None else checks.finite("state.plan", state["plan"],
                                                               shape=(c.n_w,)).copy()
        lam_x = checks.finite("state.lam_x", state["lam_x"], shape=(c.n_w,)).copy()
        lam_g = checks.finite("state.lam_g", state["lam_g"], shape=(c.n_g,)).copy()
        mu_prev = checks.finite("state.mu_prev", state["mu_prev"], shape=(NU,)).copy()
        plan_age = checks.integer("state.plan_age", state["plan_age"], minimum=0)
        fallbacks = checks.integer("state.fallbacks", state["fallbacks"], minimum=0)
        overruns = checks.integer("state.overruns", state["overruns"], minimum=0)
        held = None
        if self._lag is not None:
            lag_state = state["lag"]
            if not isinstance(lag_state, dict) or set(lag_state) != {"predictor", "held"}:
                raise ValueError(f"state.lag must have the keys 'predictor' and 'held', got {lag_state!r}")
            if lag_state["held"] is not None:
                sizes = {"mu": NU, "eta_end": NP, "preview_used": 1, "stats": len(STATS_LABELS)}
                if not isinstance(lag_state["held"], dict) or set(lag_state["held"]) != set(sizes):
                    raise ValueError(f"state.lag.held must have the keys {tuple(sizes)}, got "
                                     f"{lag_state['held']!r}")
                held = {k: checks.finite(f"state.lag.held.{k}", v, shape=(sizes[k],)).copy()
                        for k, v in lag_state["held"].items()}
            self._lag.set_state(lag_state["predictor"])
        predicted = None
        if self.rti and state["rti"] is not None:
            r = state["rti"]
            if not isinstance(r, dict) or set(r) != {"ref", "tau_E", "dtau_dnu", "nu_hat"} or w is None:
                raise ValueError(f"state.rti must be None or have the keys 'ref', 'tau_E', 'dtau_dnu', "
                                 f"'nu_hat' (with a warm start w), got {r!r}")
            predicted = {"ref": checks.finite("state.rti.ref", r["ref"], shape=(c.N, NP)).copy(),
                         "tau_E": checks.finite("state.rti.tau_E", r["tau_E"], shape=(c.N, NP)).copy(),
                         "dtau_dnu": None if r["dtau_dnu"] is None else checks.finite(
                             "state.rti.dtau_dnu", r["dtau_dnu"], shape=(c.N, 9)).copy(),
                         "nu_hat": checks.finite("state.rti.nu_hat", r["nu_hat"], shape=(NX - NP,)).copy()}
        self.cpd.set_state(state["cpd"])
        self._held = held
        self._w, self._plan, self._lam_x, self._lam_g = w, plan, lam_x, lam_g
        self._mu_prev, self._plan_age = mu_prev, plan_age
        self._fallbacks, self._overruns = fallbacks, overruns
        self._generation += 1
        self._decisions.clear()
        if self.rti:
            self._prepare(predicted)

    # -- one decision -----------------------------------------------------------------------
    def _read(self, inputs):
        return self._read_tables(inputs)[:5]

    def _read_tables(self, inputs):
        """The inputs checked: x_hat, the reference r_0..r_N, the stage loads, whether the
        preview is used, the load Jacobian (or None), and the whole tables (reference,
        preview, Jacobian: every row the inputs carry; the RTI predicts its next problem
        from them)."""
        N = self.N
        x_hat = _vector(inputs, "x_hat", NX)
        ref_all = _vector(inputs, "x_ref_horizon", minimum=NP * (N + 1)).reshape(-1, NP)
        ref = ref_all[:N + 1]
        tau_pred = _vector(inputs, "tau_pred", minimum=NP * N, required=False)
        valid = _vector(inputs, "preview_valid", 1, required=False)
        use = (self.use_preview and tau_pred is not None and valid is not None
               and valid[0] >= 0.5)
        tau_E = tau_pred.reshape(-1, NP)[:N] if use else np.zeros((N, NP))
        jac_all = _vector(inputs, "dtau_dnu", minimum=9 * N, required=False, width=9)
        # The load's velocity dependence, with the load it belongs to (module docstring).
        use_jac = use and jac_all is not None and self.config.load_velocity
        jac = jac_all.reshape(-1, 9)[:N] if use_jac else None
        tables = (ref_all, tau_pred.reshape(-1, NP) if use else None,
                  jac_all.reshape(-1, 9) if use_jac else None)
        return x_hat, ref, tau_E, use, jac, tables

    def _guess(self, x_hat: np.ndarray):
        """Initial guess: the warm start with its first state replaced by x_hat, or cold."""
        lay = self.layout
        if self._w is None:
            w = lay.pack(np.repeat(x_hat[None, :], self.N + 1, axis=0), np.zeros((self.N, NU)))
        else:
            w = self._w.copy()
            w[lay.x[0]] = x_hat
        return w

    def _decide(self, inputs) -> Decision:
        x_hat, ref, tau_E, use, jac, tables = self._read_tables(inputs)
        key = (self._generation, x_hat.tobytes(), ref.tobytes(), tau_E.tobytes(), use,
               None if jac is None else jac.tobytes())
        known = self._decisions.get(key)
        if known is not None:
            return known
        if self.rti:
            # The RTI linearises at the shifted previous solution as it is (its initial state
            # is embedded in the QP, ``nmpc_rti``); None: the first solve, a converged SQP.
            sol = self.ocp.solve(x_hat, ref[1:], tau_E, self._mu_prev, self._w, self._lam_x, self._lam_g,
                                 jac if jac is not None and jac.any() else None)
        elif jac is not None and jac.any():
            sol = self._ocp_linearised.solve(x_hat, ref[1:], tau_E, self._mu_prev, self._guess(x_hat),
                                             self._lam_x, self._lam_g, jac)
        else:
            sol = self.ocp.solve(x_hat, ref[1:], tau_E, self._mu_prev, self._guess(x_hat),
                                 self._lam_x, self._lam_g)
        d = Decision()
        d.solution, d.preview_used, d.tables = sol, use, tables
        d.x_hat, d.ref_now = x_hat, ref[0]        # what _commit steps the C-PD with
        d.solve_time = sol.solve_time if self.timing else 0.0
        d.iterations = sol.iterations
        d.overrun = self.time_limit > 0.0 and sol.solve_time > self.time_limit
        d.status = sol.status
        if d.overrun and self.time_limit_action == "fallback" and sol.success:
            d.status = nmpc_ocp.TIME_LIMIT
        lay = self.layout
        if d.status == nmpc_ocp.SOLVED:
            d.fallback = FALLBACK_NONE
            d.mu = np.clip(lay.controls(sol.w)[0], -1.0, 1.0)
            d.eta_end = lay.states(sol.w)[-1, :NP]
        elif self._plan is not None and self._plan_age + 1 < self.N:
            d.fallback = FALLBACK_PLAN
            d.mu = np.clip(lay.controls(self._plan)[self._plan_age + 1], -1.0, 1.0)
            d.eta_end = lay.states(self._plan)[-1, :NP]
        else:
            d.fallback = FALLBACK_CPD
            d.mu = self.cpd.control(x_hat, ref[0])
            d.eta_end = x_hat[:NP].copy()
        if len(self._decisions) >= DECISIONS_KEPT:
            del self._decisions[next(iter(self._decisions))]     # the oldest
        self._decisions[key] = d
        return d

    # -- Component --------------------------------------------------------------------------
    def output(self, t: float, inputs) -> Dict[str, np.ndarray]:
        if self._held is not None:
            self._read(inputs)                     # validate them all the same
            return {k: v.copy() for k, v in self._held.items()}
        return self._decide(inputs).outputs(self._fallbacks, self._overruns)

    def advance(self, t: float, h: float, inputs) -> None:
        h = checks.positive("h", h)
        if abs(h - self.dt) > 1e-9 * self.dt:
            raise ValueError(f"h must equal the controller's dt = {self.dt!r}, got {h!r}")
        if self._lag is not None:
            self._lag_advance(t, h, inputs)
            return
        self._commit(t, h, inputs)

    def _lag_advance(self, t: float, h: float, inputs) -> None:
        """Lag mode (module docstring): record the command applied over [t_k, t_{k+1}], then
        solve for and hold the one for [t_{k+1}, t_{k+2}]."""
        x_hat, _, tau_E, use, _ = self._read(inputs)
        N = self.N
        ref_all = _vector(inputs, "x_ref_horizon", minimum=NP * (N + 2))
        if self._held is None:      # the first step: the command the plain law gave now
            mu_now = self._decide(inputs).mu.copy()
            self._commit(t, h, inputs)
        else:
            mu_now = self._held["mu"]
        self._lag.push(mu_now, tau_E[0] if use else np.zeros(NP))
        shifted = {"x_hat": self._lag.predict(x_hat, observe=not use), "x_ref_horizon": ref_all[NP:]}
        if use:
            tau_all = _vector(inputs, "tau_pred", minimum=NP * (N + 1))
            shifted["tau_pred"] = tau_all[NP:]
            if "dtau_dnu" in inputs:
                shifted["dtau_dnu"] = _vector(inputs, "dtau_dnu", minimum=9 * (N + 1), width=9)[9:]
        if "preview_valid" in inputs:
            shifted["preview_valid"] = inputs["preview_valid"]
        d = self._decide(shifted)
        held = d.outputs(self._fallbacks, self._overruns)
        self._commit(t, h, shifted)
        self._held = held

    def _commit(self, t: float, h: float, inputs) -> None:
        """Apply the decision on ``inputs``: warm start, plan, counters, the C-PD's memory."""
        d = self._decide(inputs)
        x_hat, ref_now = d.x_hat, d.ref_now        # the inputs the decision was made on
        lay = self.layout
        if d.fallback == FALLBACK_NONE:
            sol = d.solution
            self._plan, self._plan_age = sol.w.copy(), 0
            self._w = lay.shift(sol.w)
            self._lam_x = lay.shift(sol.lam_x)
            self._lam_g = _shift_constraint_multipliers(sol.lam_g, self.N)
        else:
            self._fallbacks += 1
            if self._plan is not None:
                self._plan_age += 1
                self._w = lay.shift(self._plan, self._plan_age + 1)
                if self._plan_age + 1 >= self.N:
                    self._plan = None         # used up: the C-PD takes over from here
                    if self.rti:
                        # No plan to linearise at: the next solve starts afresh from the
                        # estimate (the RTI's first solve, a converged SQP).
                        self._w = None
            self._lam_x = np.zeros(self.config.n_w)
            self._lam_g = np.zeros(self.config.n_g)
        self._overruns += int(d.overrun)
        self._mu_prev = d.mu.copy()
        self.cpd.advance(t, h, {"x_hat": x_hat, "x_ref": ref_now})
        self._generation += 1
        self._decisions.clear()
        if self.rti:
            self._prepare(self._predict(d.tables, x_hat) if self._w is not None else None)

    def _predict(self, tables, x_hat) -> Dict[str, Optional[np.ndarray]]:
        """The next problem's parameters from this step's input tables, one row later (the
        last row repeated where the inputs end): the RTI prepares its next QP with them.
        ``nu_hat``: the velocity the tables' loads were evaluated at (this step's estimate,
        ``components.dswp``), which their Jacobian ``dtau_dnu`` is relative to: the stage
        loads tau_E,k + J_k (nu_k - nu_hat) then predict the next step's, whose tables are
        evaluated at the next estimate (not at the plan's next velocity: that pairs this
        step's loads with another velocity, off by J times one step's change of nu)."""
        N = self.N
        ref_all, tau_all, jac_all = tables
        rows = np.arange(1, N + 1)

        def later(table, first):
            return table[np.minimum(rows + first, len(table) - 1)]
        jac = None
        if jac_all is not None:
            jac = later(jac_all, 0)
            jac = jac if jac.any() else None
        return {"ref": later(ref_all, 1),
                "tau_E": later(tau_all, 0) if tau_all is not None else np.zeros((N, NP)),
                "dtau_dnu": jac, "nu_hat": np.array(x_hat[3:], dtype=float)}

    def _prepare(self, predicted) -> None:
        """The RTI's preparation of the next QP at the warm start (``nmpc_rti``)."""
        self._predicted = predicted
        self.ocp.discard_preparation()
        if predicted is not None:
            self.ocp.prepare(self._w, predicted["ref"], predicted["tau_E"], self._mu_prev,
                             predicted["dtau_dnu"], predicted["nu_hat"],
                             self._lam_g[NX * (self.N + 1)])

    # -- convenience ------------------------------------------------------------------------
    @property
    def fallbacks(self) -> int:
        """Number of steps so far at which a fallback was applied."""
        return self._fallbacks

    def prediction(self, t: float, inputs) -> tuple:
        """(states (N + 1, 6), controls (N, 3), status) of the solve at these inputs, as
        :meth:`output` computes it (side-effect free): the solver's iterate even when the
        solve failed (then not applied)."""
        sol = self._decide(inputs).solution
        return self.layout.states(sol.w), self.layout.controls(sol.w), sol.status

    def last_plan(self) -> Optional[tuple]:
        """(states (N + 1, 6), controls (N, 3)) of the last successful solve, or None."""
        if self._plan is None:
            return None
        return self.layout.states(self._plan), self.layout.controls(self._plan)


def _shift_constraint_multipliers(lam_g: np.ndarray, N: int) -> np.ndarray:
    """Constraint multipliers one step later. Rows: x_0 = x_hat (6), the N shooting gaps
    x_{k+1} - F(x_k, ...) (6 each), the terminal set (1), and with the soft state set its
    upper and lower rows (2 per stage 1..N each). The gap ending at x_1 becomes the
    initial-value row (the same sign on the same state), the others (and the state set's rows)
    move up one stage, the last is repeated, the terminal multiplier is kept."""
    def later(block, width):
        rows = block.reshape(-1, width)
        return np.concatenate([rows[1:], rows[-1:]]).ravel()
    n_term = NX * (N + 1)
    out = [later(lam_g[:n_term], NX), lam_g[n_term:n_term + 1]]
    soft = lam_g[n_term + 1:]
    if soft.size:
        half = soft.size // 2
        out += [later(soft[:half], 2), later(soft[half:], 2)]
    return np.concatenate(out)
