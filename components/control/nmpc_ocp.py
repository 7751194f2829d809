"""The NMPC's optimal control problem (paper, Section "NMPC Formulation"): eq. `nmpc_ode`
discretised by RK4, the quadratic tracking cost eq. `nmpc_cost_function` with a
delta-mu penalty, |mu| <= 1, a terminal set and, optionally, the state set X as soft bounds,
solved by direct multiple shooting with IPOPT (the paper's solver) or CasADi's SQP method
(here), or by the Gauss-Newton SQP with condensed QPs of ``components.control.nmpc_rti``
(``solver`` "rti" and "sqp", which share this module's configuration, layout and problem).

Problem (built once per configuration)
----------------------------------------------------
Decision variables, interleaved stage by stage (a banded KKT matrix)::

    w = [x_0, mu_0, x_1, mu_1, ..., x_{N-1}, mu_{N-1}, x_N, s]

x_k = [x, depth, theta, u, w, q] and mu_k = [surge, heave, pitch]; s >= 0 is the slack of
the softened terminal set (present, and fixed to 0 by its bounds, when the set is hard).
Parameters::

    p = [x_hat (6), r_1..r_N (3 N), tau_E,0..tau_E,N-1 (3 N), mu_prev (3)
         (, J_0..J_{N-1} (9 N) with load_velocity)]

r_k = [x, depth, theta] the reference at t + k dt, tau_E,k the predicted wave load held over
[t + k dt, t + (k + 1) dt] (zero-order hold, as the vehicle holds it), mu_prev the control
applied over the previous step. With ``load_velocity`` the load of stage k is
tau_E,k + J_k (nu_k - nu_hat): J_k = d tau_E / d nu (3 x 3, row-major; the DSWP's
``dtau_dnu``) carries the relative physics terms (``components.waves.physics``), which the
predictor evaluates at the estimate nu_hat, to the velocity nu_k the plan predicts at the
start of the stage (exact for the relative Munk term, whose dependence on nu is affine; the
relative drag's slope). It is the plant's own rule, which evaluates the load at the
vehicle's velocity at t_k and holds it over the step. With the paper's absolute forms J = 0
and the load is tau_E,k as without it.

Constraints (multiple shooting)::

    x_0 = x_hat                                              (initial value embedding)
    x_{k+1} = F(x_k, B_mu mu_k, tau_E,k),  k = 0..N-1        (RK4, eq. `nmpc_ode`;
                                                              load_velocity: the load above)
    |mu_k| <= 1 (element-wise bounds)
    |p_N - r_N,p|^2 <= rho^2 + s                             (terminal set X_f)

F is ``n_substeps`` RK4 sub-steps over dt of ``components.vehicle.dynamics.rhs`` (the
vehicle's own right-hand side, symbolic) with ``components.vehicle.integrate.rk4_step``;
B_mu = diag(tau_max) is ``components.vehicle.thrusters.tau_max``.

Terminal set. The paper takes "a constant radius region surrounding the trajectory
set-point" rather than a zero-error constraint. Here it is the disc of radius rho (m) about
the reference position [x, depth] at the horizon's end (pitch has no natural common scale
with metres and is left to the weights). ``terminal="soft"`` (default) adds the slack s >= 0
with the exact-penalty cost w_s s: whenever the disc is reachable and w_s exceeds the
constraint's multiplier the solution is the hard one; when a wave pushes the vehicle so far
that the disc cannot be reached within N dt the problem stays feasible and the solver still
returns the best plan instead of failing (a fallback). ``terminal="hard"`` fixes s = 0: the
paper's constraint as written, which makes an unreachable disc an infeasible problem.
The penalty w_s = 1e3 per m^2 (``terminal_weight``) is 4 times the terminal weight P on
position: large enough that the disc binds whenever it is reachable, small enough that an
unreachable disc does not dominate the cost. Measured on the top leg of the W2 mission (3 m
deep, 90 s, true-sea preview, pitch-retuned weights): the SQP method missed 9 of 901 solves
with w_s = 1e4 and none with 1e3 or 1e2, with the same tracking errors to 1 mm.

State set X (``pitch_max`` > 0 and ``pitch_rate_max`` > 0; the paper states x_k in X without
giving X). Soft bounds at stages k = 1..N, exact L1 penalties on slacks sigma >= 0 appended to
w after s (two per stage, ``Layout.sigma``), and 4 N rows appended to g::

    theta_k - sigma_k <= pitch_max,   -theta_k - sigma_k <= pitch_max
    q_k - sigma'_k <= pitch_rate_max, -q_k - sigma'_k <= pitch_rate_max
    cost + soft_weight * sum(sigma)

Whenever the bounds can be met and soft_weight exceeds their multipliers the solution is the
hard-bounded one; when a wave makes them unreachable the problem stays feasible. Off (the
default) the problem is exactly the one above, with the same variables and rows.

Cost (eq. `nmpc_cost_function`, pose error e_k = eta_k - r_k in the earth frame, theta in
radians)::

    J = e_N^T P e_N + sum_{k=1}^{N-1} e_k^T Q e_k
        + sum_{k=0}^{N-1} (mu_k^T R mu_k + dmu_k^T R_d dmu_k) + w_s s
    dmu_0 = mu_0 - mu_prev,  dmu_k = mu_k - mu_{k-1}

(the k = 0 pose term is fixed by x_0 = x_hat and dropped). P, Q, R, R_d are diagonal.

Hessian. ``hessian="exact"`` lets the solver use CasADi's exact Hessian of the Lagrangian
(IPOPT's default, as in the paper). ``hessian="gauss-newton"`` supplies the Lagrangian's
Hessian without the curvature of the shooting constraints: the cost's constant Hessian plus
the terminal constraint's own (2 lambda_f on p_N). It is positive semi-definite, so every QP
of the SQP method is convex, and constant but for one entry, so it costs nothing to
evaluate. Its convergence is linear, at a rate set by the neglected curvature times the
shooting multipliers: 2-4 iterations per warm-started step in still water and moderate
waves, tens when the waves overpower the thrusters (saturated plans, large multipliers).
The SQP method with the exact Hessian needs fewer iterations there but its QPs can be
nonconvex: with qrqp it failed on 8 of 3201 steps of the W1 mission (and one solve took
4 s), where Gauss-Newton with up to 100 iterations failed on 2.

Evaluation. The NLP is written in CasADi MX with the shooting step F (an SX function) mapped
over the horizon. ``codegen=True`` (default) generates C for the functions the solver
evaluates (the NLP, its gradient, constraint Jacobian and Lagrangian Hessian: one copy of F
and its derivatives, about 0.6 MB of C for N = 20), compiles it once into a disk cache
(``components.control.codegen``: 2-4 s per problem, keyed by the source) and loads it into
the solver. ``codegen=False``, or any failure to compile (no compiler, a compiler error, an
unwritable cache; a ``RuntimeWarning`` says which), expands the same graph into SX and
evaluates it in CasADi's virtual machine: the same iterates to rounding (tested), about 4x
slower derivative evaluations (``benchmarks/bench_nmpc.py``, one run, the co-simulated W2
mission: median solve IPOPT 5.9 ms in the virtual machine and 3.0 ms compiled, with the
paper's weights; the SQP method 2.2 and 1.3 ms with the retuned weights).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Dict, Optional, Tuple

import numpy as np

from .. import caches, checks, limits
from . import codegen
from ..parameters import TABLE_II, BlueROV2
from ..vehicle import dynamics, thrusters
from ..vehicle.integrate import rk4_step

NX, NU, NP = 6, 3, 3           # state, control, pose sizes
SOLVERS = ("ipopt", "sqpmethod", "rti", "sqp")
"""IPOPT (the paper's), CasADi's SQP method, and the real-time iteration and converged SQP of
``components.control.nmpc_rti`` (Gauss-Newton, condensed QPs by DAQP)."""
QP_ENGINE_SOLVERS = ("rti", "sqp")
QP_SOLVERS = ("qrqp", "osqp", "qpoases", "hpipm", "daqp", "proxqp", "highs")
HESSIANS = ("exact", "gauss-newton")
TERMINALS = ("soft", "hard")

# Solver status codes (the NMPC's ``stats.status`` output).
SOLVED = 0
ITERATION_LIMIT = 1
INFEASIBLE = 2
FAILED = 3
TIME_LIMIT = 4
STATUS_NAMES = {SOLVED: "solved", ITERATION_LIMIT: "iteration limit", INFEASIBLE: "infeasible",
                FAILED: "solver failure", TIME_LIMIT: "time limit exceeded"}

_IPOPT_STATUS = {
    "Solve_Succeeded": SOLVED,
    "Solved_To_Acceptable_Level": SOLVED,
    "Maximum_Iterations_Exceeded": ITERATION_LIMIT,
    "Infeasible_Problem_Detected": INFEASIBLE,
    "Maximum_CpuTime_Exceeded": TIME_LIMIT,
    "Maximum_WallTime_Exceeded": TIME_LIMIT,
}
_SQP_STATUS = {
    "Solve_Succeeded": SOLVED,
    "Maximum_Iterations_Exceeded": ITERATION_LIMIT,
}


@dataclass(frozen=True)
class OcpConfig:
    """Everything that shapes the problem and the solver (hashable: one build per value).

    Q, P, R, R_delta: diagonals of the weights (surge/x, heave/depth, pitch/theta).
    """

    N: int = 20
    dt: float = 0.1
    Q: Tuple[float, float, float] = (250.0, 250.0, 250.0)
    P: Tuple[float, float, float] = (250.0, 250.0, 250.0)
    R: Tuple[float, float, float] = (1.0, 1.0, 1.0)
    R_delta: Tuple[float, float, float] = (1.0, 1.0, 1.0)
    terminal: str = "soft"
    terminal_radius: float = 0.5
    terminal_weight: float = 1.0e3
    solver: str = "ipopt"
    qp_solver: str = "qrqp"
    hessian: str = "exact"
    max_iter: int = 100
    tol: float = 1.0e-6
    tol_du: float = 1.0e-6
    n_substeps: int = 1
    codegen: bool = True
    load_velocity: bool = False
    pitch_max: float = 0.0
    pitch_rate_max: float = 0.0
    soft_weight: float = 1.0e3
    line_search: bool = False
    params: BlueROV2 = TABLE_II

    def __post_init__(self):
        checks.integer("N", self.N, minimum=1)
        checks.positive("dt", self.dt)
        for name in ("Q", "P", "R", "R_delta"):
            v = checks.finite(name, getattr(self, name), shape=(3,))
            if np.any(v < 0.0):
                raise ValueError(f"{name} must be >= 0 per DoF, got {v.tolist()!r}")
            object.__setattr__(self, name, tuple(float(a) for a in v))
        if self.terminal not in TERMINALS:
            raise ValueError(f"terminal must be one of {TERMINALS}, got {self.terminal!r}")
        checks.positive("terminal_radius", self.terminal_radius)
        checks.positive("terminal_weight", self.terminal_weight)
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.qp_solver not in QP_SOLVERS:
            raise ValueError(f"qp_solver must be one of {QP_SOLVERS}, got {self.qp_solver!r}")
        if self.hessian not in HESSIANS:
            raise ValueError(f"hessian must be one of {HESSIANS}, got {self.hessian!r}")
        checks.integer("max_iter", self.max_iter, minimum=0, maximum=limits.MAX_ITER)
        checks.positive("tol", self.tol)
        checks.positive("tol_du", self.tol_du)
        checks.integer("n_substeps", self.n_substeps, minimum=1, maximum=limits.NMPC_SUBSTEPS)
        if not isinstance(self.codegen, (bool, np.bool_)):
            raise ValueError(f"codegen must be True or False, got {self.codegen!r}")
        if not isinstance(self.load_velocity, (bool, np.bool_)):
            raise ValueError(f"load_velocity must be True or False, got {self.load_velocity!r}")
        checks.non_negative("pitch_max", self.pitch_max)
        checks.non_negative("pitch_rate_max", self.pitch_rate_max)
        if (self.pitch_max > 0.0) != (self.pitch_rate_max > 0.0):
            raise ValueError(f"pitch_max and pitch_rate_max bound the state set together: both > 0 or "
                             f"both 0 (none), got {self.pitch_max!r} and {self.pitch_rate_max!r}")
        checks.positive("soft_weight", self.soft_weight)
        if not isinstance(self.line_search, (bool, np.bool_)):
            raise ValueError(f"line_search must be True or False, got {self.line_search!r}")
        if self.line_search and self.solver != "rti":
            raise ValueError(f"line_search shortens the RTI's step (solver 'rti'; the SQP has its own), "
                             f"got solver={self.solver!r}")
        if self.solver in QP_ENGINE_SOLVERS and self.hessian != "gauss-newton":
            raise ValueError(f"solver {self.solver!r} takes the Gauss-Newton Hessian only, got "
                             f"hessian={self.hessian!r}")
        if not isinstance(self.params, BlueROV2):
            raise ValueError(f"params must be a BlueROV2, got {self.params!r}")

    @property
    def n_soft(self) -> int:
        """Number of slacks of the soft state set (pitch and pitch rate at stages 1..N)."""
        return 2 * self.N if self.pitch_max > 0.0 else 0

    @property
    def n_w(self) -> int:
        """Number of decision variables."""
        return (NX + NU) * self.N + NX + 1 + self.n_soft

    @property
    def n_g(self) -> int:
        """Number of constraints."""
        return NX * (self.N + 1) + 1 + 2 * self.n_soft


@dataclass
class Solution:
    """One solve: the primal/dual iterate, the plan and the solver's verdict."""

    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    status: int
    return_status: str
    iterations: int
    solve_time: float

    @property
    def success(self) -> bool:
        return self.status == SOLVED


class Layout:
    """Index maps of w for one horizon N (module docstring); ``n_soft`` slacks of the state
    set follow s, two per stage 1..N (pitch, pitch rate)."""

    def __init__(self, N: int, n_soft: int = 0):
        self.N = N
        stride = NX + NU
        self.x = np.array([[stride * k + i for i in range(NX)] for k in range(N + 1)])
        self.u = np.array([[stride * k + NX + i for i in range(NU)] for k in range(N)])
        self.s = stride * N + NX
        self.sigma = self.s + 1 + np.arange(n_soft).reshape(-1, 2)
        self._shift_index = {}

    def states(self, w: np.ndarray) -> np.ndarray:
        """(N + 1, 6) predicted states."""
        return w[self.x]

    def controls(self, w: np.ndarray) -> np.ndarray:
        """(N, 3) planned controls."""
        return w[self.u]

    def pack(self, X: np.ndarray, U: np.ndarray, s: float = 0.0, sigma=None) -> np.ndarray:
        w = np.zeros(self.s + 1 + self.sigma.size)
        w[self.x] = X
        w[self.u] = U
        w[self.s] = s
        if sigma is not None:
            w[self.sigma] = sigma
        return w

    def shift(self, w: np.ndarray, steps: int = 1) -> np.ndarray:
        """The plan (or its bound multipliers) ``steps`` steps later: drop the first stages,
        repeat the last; the terminal slack (or its multiplier) is kept. One gather by an
        index map made once per ``steps`` (called twice per NMPC step)."""
        n = min(steps, self.N)
        index = self._shift_index.get(n)
        if index is None:
            def later(rows):
                return rows[np.minimum(np.arange(len(rows)) + n, len(rows) - 1)]
            index = np.arange(self.s + 1 + self.sigma.size)
            index[self.x] = later(self.x)
            index[self.u] = later(self.u)
            if self.sigma.size:
                index[self.sigma] = later(self.sigma)
            self._shift_index[n] = index
        return np.asarray(w, dtype=float)[index]


def shooting_step(config: OcpConfig):
    """x_{k+1} = F(x_k, mu_k, tau_E,k) as a ``casadi.Function`` (RK4 of eq. `nmpc_ode`);
    with ``load_velocity`` F(x_k, mu_k, tau_E,k, J_k, nu_hat), the load
    tau_E,k + J_k (nu_k - nu_hat) held over the stage (module docstring)."""
    import casadi
    x = casadi.SX.sym("x", NX)
    mu = casadi.SX.sym("mu", NU)
    tau_E = casadi.SX.sym("tau_E", NP)
    tau = casadi.DM(thrusters.tau_max(config.params)) * mu
    inputs, names = [x, mu, tau_E], ["x", "mu", "tau_E"]
    load = tau_E
    if config.load_velocity:
        jac = casadi.SX.sym("dtau_dnu", 9)
        nu_hat = casadi.SX.sym("nu_hat", 3)
        # Row-major 3 x 3: reshape fills column-major, so transpose.
        load = tau_E + casadi.mtimes(casadi.reshape(jac, 3, 3).T, x[3:] - nu_hat)
        inputs, names = inputs + [jac, nu_hat], names + ["dtau_dnu", "nu_hat"]
    x_next = rk4_step(lambda s, a, b: dynamics.rhs(s, a, b, config.params), x, config.dt,
                      config.n_substeps, tau, load)
    return casadi.Function("F", inputs, [x_next], names, ["x_next"])


def ipopt_options(c: OcpConfig) -> Dict:
    """IPOPT's options for ``c``: silent, ``c``'s iteration cap and tolerance, and the warm
    start from the shifted previous primal-dual solution (module ``nmpc``)."""
    return {"print_level": 0, "sb": "yes", "max_iter": c.max_iter, "tol": c.tol,
            "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
            "warm_start_bound_frac": 1e-6, "warm_start_mult_bound_push": 1e-6, "mu_init": 1e-3}


class TrackingOcp:
    """The NLP of the module docstring and its solver, for one :class:`OcpConfig`.

    ``compiled`` tells which evaluation backend the solver uses (module docstring,
    "Evaluation"); ``codegen_error`` says why compilation was not used, when it was asked for
    (the NMPC warns about it, every time it is built).
    """

    def __init__(self, config: OcpConfig, ipopt: Optional[Dict] = None):
        """``ipopt``: IPOPT options over :func:`ipopt_options` (for measurements; the NMPC
        uses none)."""
        import casadi
        self.config = c = config
        if c.solver in QP_ENGINE_SOLVERS:
            raise ValueError(f"solver {c.solver!r} is components.control.nmpc_rti's, not an nlpsol")
        self.layout = Layout(c.N, c.n_soft)
        nlp, hess_lag = _nlp(c)
        # Silent: no banner, no iteration log, no warnings of evaluations at trial points
        # (a failed solve is reported through the status instead).
        opts: Dict = {"print_time": False, "error_on_fail": False, "show_eval_warnings": False}
        if c.solver == "ipopt":
            opts["ipopt"] = {**ipopt_options(c), **(ipopt or {})}
        else:
            opts.update({
                "qpsol": c.qp_solver, "max_iter": c.max_iter, "tol_pr": c.tol, "tol_du": c.tol_du,
                "print_header": False, "print_iteration": False, "print_status": False,
                "qpsol_options": _qp_options(c.qp_solver),
            })
        self.compiled = False
        self.codegen_error = None
        self.solver = None
        if c.codegen:
            try:
                self.solver = _compiled_solver(c, nlp, hess_lag, opts)
                self.compiled = True
            except codegen.CodegenError as e:
                self.codegen_error = str(e)
        if self.solver is None:
            if hess_lag is not None:
                opts["hess_lag"] = hess_lag.expand()
            self.solver = casadi.nlpsol("nmpc", c.solver, nlp, {**opts, "expand": True})
        self._call = _SolverCall(self.solver)
        self._status_map = _IPOPT_STATUS if c.solver == "ipopt" else _SQP_STATUS
        self._p = np.zeros(nlp["p"].numel())
        lbx = np.full(c.n_w, -np.inf)
        ubx = np.full(c.n_w, np.inf)
        lay = self.layout
        lbx[lay.u] = -1.0
        ubx[lay.u] = 1.0
        lbx[lay.s] = 0.0
        ubx[lay.s] = np.inf if c.terminal == "soft" else 0.0
        lbg = np.zeros(c.n_g)
        ubg = np.zeros(c.n_g)
        n_term = NX * (c.N + 1)
        lbg[n_term] = -np.inf
        ubg[n_term] = c.terminal_radius ** 2
        if c.n_soft:
            lbx[lay.sigma] = 0.0
            lbg[n_term + 1:] = -np.inf
            ubg[n_term + 1:] = np.tile([c.pitch_max, c.pitch_rate_max], 2 * c.N)
        self.bounds = (lbx, ubx, lbg, ubg)

    def parameters(self, x_hat, ref, tau_E, mu_prev, dtau_dnu=None) -> np.ndarray:
        """p from x_hat (6,), ref (N, 3) = r_1..r_N, tau_E (N, 3), mu_prev (3,) and, with
        ``load_velocity``, dtau_dnu (N, 3, 3) (None: zero)."""
        N = self.config.N
        p = self._p
        p[:NX] = x_hat
        p[NX:NX + NP * N] = np.ravel(ref)             # column-major (3, N) == row-major (N, 3)
        p[NX + NP * N:NX + 2 * NP * N] = np.ravel(tau_E)
        p[NX + 2 * NP * N:NX + 2 * NP * N + NU] = mu_prev
        if self.config.load_velocity:
            p[NX + 2 * NP * N + NU:] = 0.0 if dtau_dnu is None else np.ravel(dtau_dnu)
        return p

    def solve(self, x_hat, ref, tau_E, mu_prev, w0, lam_x0, lam_g0, dtau_dnu=None) -> Solution:
        """Solve from the initial guess (w0, lam_x0, lam_g0); never raises on solver failure."""
        lbx, ubx, lbg, ubg = self.bounds
        p = self.parameters(x_hat, ref, tau_E, mu_prev, dtau_dnu)
        t0 = time.perf_counter()
        # nlpsol inputs: x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0
        w, lam_x, lam_g, stats = self._call(w0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0)
        solve_time = time.perf_counter() - t0
        return_status = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", -1))
        if bool(stats.get("success", False)) and np.all(np.isfinite(w)):
            status = SOLVED
        else:
            status = self._status_map.get(return_status, FAILED)
            if status == SOLVED:        # "success" false or non-finite despite the message
                status = FAILED
        return Solution(w, lam_x, lam_g, status, return_status, iterations, solve_time)


class _SolverCall:
    """Numeric calls of an ``nlpsol`` Function through ``Function.buffer()`` (in place on
    numpy memory, as ``components.vehicle.compiled.NumericFunction``), returning the primal
    solution, the multipliers and the solver statistics of that very call."""

    def __init__(self, solver):
        self._buffer, self._eval = solver.buffer()
        self._args = []
        for i in range(solver.n_in()):
            arr = np.zeros(solver.sparsity_in(i).numel())
            self._buffer.set_arg(i, memoryview(arr))
            self._args.append(arr)
        self._res = []
        for i in range(solver.n_out()):
            arr = np.zeros(solver.sparsity_out(i).numel())
            self._buffer.set_res(i, memoryview(arr))
            self._res.append(arr)
        names = [solver.name_out(i) for i in range(solver.n_out())]
        self._out = [names.index(n) for n in ("x", "lam_x", "lam_g")]

    def __call__(self, *args):
        for buf, value in zip(self._args, args):
            buf[:] = value
        self._eval()
        w, lam_x, lam_g = (self._res[i].copy() for i in self._out)
        return w, lam_x, lam_g, self._buffer.stats()


def _nlp(c: OcpConfig):
    """The NLP {x: w, p, f: J, g} of the module docstring in CasADi MX, the shooting step
    mapped over the horizon (one copy of F and its derivatives in generated code), and the
    Gauss-Newton Hessian of the Lagrangian as a Function when ``c.hessian`` asks for it."""
    import casadi
    N, stride = c.N, NX + NU
    w = casadi.MX.sym("w", c.n_w)
    x_hat = casadi.MX.sym("x_hat", NX)
    ref = casadi.MX.sym("ref", NP, N)          # r_1 .. r_N, column k-1
    tau_E = casadi.MX.sym("tau_E", NP, N)      # tau_E,0 .. tau_E,N-1
    mu_prev = casadi.MX.sym("mu_prev", NU)
    p = casadi.vertcat(x_hat, casadi.vec(ref), casadi.vec(tau_E), mu_prev)
    extra = []
    if c.load_velocity:
        jac = casadi.MX.sym("dtau_dnu", 9, N)    # column k: J_k row-major
        p = casadi.vertcat(p, casadi.vec(jac))
        extra = [jac, casadi.repmat(x_hat[3:], 1, N)]

    stages = casadi.reshape(w[:stride * N], stride, N)     # column k: [x_k, mu_k]
    X, U = stages[:NX, :], stages[NX:, :]
    x_N = w[stride * N:stride * N + NX]
    s = w[stride * N + NX]
    X_next = casadi.horzcat(X[:, 1:], x_N)                 # x_1 .. x_N
    dU = U - casadi.horzcat(mu_prev, U[:, :-1])
    E = X_next[:NP, :] - ref                               # e_1 .. e_N
    W_e = np.tile(np.array(c.Q)[:, None], (1, N))
    W_e[:, -1] = c.P
    J = (casadi.dot(casadi.DM(W_e), E * E)
         + casadi.dot(casadi.DM(np.tile(np.array(c.R)[:, None], (1, N))), U * U)
         + casadi.dot(casadi.DM(np.tile(np.array(c.R_delta)[:, None], (1, N))), dU * dU)
         + c.terminal_weight * s)
    e_N = x_N[:2] - ref[:2, N - 1]
    g_term = casadi.dot(e_N, e_N) - s
    F = shooting_step(c).map(N)
    g = casadi.vertcat(X[:, 0] - x_hat, casadi.vec(X_next - F(X, U, tau_E, *extra)), g_term)
    if c.n_soft:
        # The state set: |theta_k| <= pitch_max + sigma, |q_k| <= pitch_rate_max + sigma',
        # k = 1..N, slacks sigma >= 0 with the exact penalty soft_weight per unit (rad, rad/s).
        sigma = casadi.reshape(w[stride * N + NX + 1:], 2, N)      # column k-1: stage k
        soft = X_next[[2, 5], :]
        g = casadi.vertcat(g, casadi.vec(soft - sigma), casadi.vec(-soft - sigma))
        J = J + c.soft_weight * casadi.sum1(casadi.vec(sigma))
    nlp = {"x": w, "p": p, "f": J, "g": g}
    if c.hessian != "gauss-newton":
        return nlp, None
    lam_f = casadi.MX.sym("lam_f")
    lam_g = casadi.MX.sym("lam_g", c.n_g)
    lam_term = lam_g[-1] if not c.n_soft else lam_g[NX * (N + 1)]
    H = lam_f * casadi.hessian(J, w)[0] + lam_term * casadi.hessian(g_term, w)[0]
    # Named as the solver's own Hessian (IPOPT takes the upper triangle) so that a compiled
    # library provides it.
    out = "hess_gamma_x_x"
    if c.solver == "ipopt":
        H, out = casadi.triu(H), "triu_" + out
    hess_lag = casadi.Function("nlp_hess_l", [w, p, lam_f, lam_g], [H],
                               ["x", "p", "lam_f", "lam_g"], [out])
    return nlp, hess_lag


def _compiled_solver(c: OcpConfig, nlp, hess_lag, opts):
    """The solver of ``nlp`` over its functions compiled to C (``codegen``): the functions
    the solver evaluates are generated, compiled once into the disk cache and loaded."""
    import casadi
    try:
        proto = casadi.nlpsol("nmpc", c.solver, nlp,
                              opts if hess_lag is None else {**opts, "hess_lag": hess_lag})
        # The oracle ("nlp": w, p -> f, g) and every derivative the solver evaluates.
        functions = [proto.oracle()] + [proto.get_function(n) for n in proto.get_function()]
    except RuntimeError as e:
        raise codegen.CodegenError(f"building the solver to generate from failed: {e}") from e
    source = codegen.generate_source(functions, "nmpc_nlp")
    for attempt in range(2):
        path = codegen.library(source, "nmpc_nlp")
        try:
            return casadi.nlpsol("nmpc", c.solver, str(path), opts)
        except RuntimeError as e:
            codegen.discard(path, str(e))          # unloadable (truncated, foreign): rebuild once
            if attempt:
                raise codegen.CodegenError(f"cannot load {path}: {e}") from e


def _qp_options(name: str) -> Dict:
    quiet = {
        "qrqp": {"print_iter": False, "print_header": False, "print_info": False,
                 "error_on_fail": False},
        "osqp": {"osqp": {"verbose": False}, "error_on_fail": False},
        "qpoases": {"printLevel": "none", "error_on_fail": False},
        "hpipm": {"error_on_fail": False},
        "daqp": {"error_on_fail": False},
        "proxqp": {"error_on_fail": False},
        "highs": {"highs": {"output_flag": False}, "error_on_fail": False},
    }
    return quiet[name]


_CACHE: Dict[OcpConfig, TrackingOcp] = caches.shared({})


def tracking_ocp(config: OcpConfig) -> TrackingOcp:
    """The problem of ``config``, built once per process and shared (the solver keeps no
    state between calls but its statistics, read right after each call)."""
    ocp = _CACHE.get(config)
    if ocp is None:
        ocp = TrackingOcp(config)
        _CACHE[config] = ocp
    return ocp
