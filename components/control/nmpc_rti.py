"""The NMPC's problem (``nmpc_ocp``) by Gauss-Newton SQP on its multiple-shooting form, each
QP condensed to the controls and solved by DAQP, a dual active-set method, warm-started from
the last active set: ``solver="rti"`` (one SQP step per sample, the real-time iteration) and
``solver="sqp"`` (iterated to convergence).

The QP of one SQP step at the linearisation point w_bar = (x_bar_k, u_bar_k, s_bar, sigma_bar)
(Gauss-Newton: the cost is a sum of squares of affine residuals, so its Hessian is exact and
constant; the curvature of the shooting constraints is left out)::

    min   J(w_bar + dw) to second order
    s.t.  dx_0 = x_hat - x_bar_0                                   (initial value embedding)
          dx_{k+1} = A_k dx_k + B_k du_k + D_k dl_k + c_k          (linearised RK4 step)
          |u_bar_k + du_k| <= 1, the terminal disc and the state set linearised

with A_k, B_k, D_k the Jacobians of the shooting step F (``nmpc_ocp.shooting_step``) in the
state, the control and the load held over the stage, c_k = F(x_bar_k, u_bar_k, l_k) -
x_bar_{k+1} the shooting gap, and dl_k the change of the stage's load from the one the
linearisation used. The load of stage k is l_k = tau_E,k + J_k (nu_k - nu_hat) with
``load_velocity`` (J_k = dtau_dnu[k]), else tau_E,k: so A_k gets D_k J_k on the velocity.
Eliminating dx (condensing) leaves a dense QP in z = [du (3 N), ds, dsigma]: 61 variables
with simple bounds and one row (the terminal disc) for the paper's problem, plus 2 N slacks
and 4 N rows with the soft state set.

Preparation and feedback (the real-time split). What depends only on the linearisation point
and the parameters known one step ahead is done in the preparation, right after the previous
control has been applied (the NMPC's ``advance``): the Jacobians, the condensing, the
condensed Hessian (one call of compiled C, ``rti_kernel``, with the generated CasADi
Jacobians in the same cached library, ``codegen``) and its factorisation inside DAQP. The parameters of the next problem are predicted from this step's
inputs, one row later (the reference, the preview and its Jacobian at t + (k + 1) dt). The
feedback, when the new estimate and preview arrive, only forms the gradient and bounds from
the deviations (x_hat - x_bar_0, the reference's, the load's; first order, exact in the
reference and the initial state), solves the QP from the last active set and expands the
plan: a few matrix-vector products (compiled, ``rti_kernel``) and DAQP's warm-started solve
with H already factorised. Without a compiler both run in numpy, to the same numbers up
to rounding (tested).
The predicted loads are this step's tables relative to this step's estimate's velocity (the
one the DSWP evaluated them at). The load Jacobian J_k enters the QP's matrices, which the
feedback does not correct, and a velocity-dependent preview (the consistent physics'
relative Munk moment and drag) gives a new one with every estimate: a preparation made with
another J is redone in the feedback on the new inputs (``RtiSolver.prepared_for``), so with
the load Jacobian the whole step runs after the measurement (and ``RtiSolver.prepare`` only
records its arguments, used in the feedback when the Jacobian did not change). Measured
(docs/results.md, "The real-time NMPC"): linearising with the last step's J lost control in
W1 and W2 where the RTI linearised with the new one keeps it.

Hessian regularisation. The slacks enter the cost linearly (exact penalties), so the
condensed Hessian is singular in them; the QP adds ``SLACK_PROXIMAL`` ds^2 (and per slack of
the state set). A Hessian approximation changes the step, never the fixed point: a converged
SQP solves the same problem as IPOPT (tested). The terminal constraint's own curvature
2 lambda_f on p_N (lambda_f its multiplier of the last QP) is kept, as the Gauss-Newton
Hessian of ``nmpc_ocp`` does.

Active set and determinism. Each QP starts from the active set of the previous solution
shifted by one stage (the bound and row multipliers, shifted as the NMPC shifts its warm
start), passed to DAQP explicitly every time; DAQP's workspace is updated in a fixed order
(H and A in the preparation, gradient, bounds and active set in the feedback), whose result
does not depend on the workspace's history (tested). So a solve is a function of the
linearisation point, the multipliers and the inputs, and a controller restored from its state
continues bit-identically. A QP that fails from the warm start is solved once more from an
empty active set; one that fails again (DAQP's exit flag not optimal, a non-finite step) is a
failed solve, and the NMPC falls back (``components.control.nmpc``, "Fallback").

SQP. ``solver="sqp"`` repeats the step at the new iterate with the current parameters until
the step is below ``tol_du`` (infinity norm over controls, states and slacks) and the
shooting gaps below ``tol``; ``max_iter`` steps without convergence are an iteration limit.
The RTI's first solve, with no previous solution, is such a converged SQP from the estimate
held and mu = 0 (an RTI step from a cold guess would apply a poor first control).

Line search (``line_search``, the RTI only). The RTI's full step solves the problem
linearised at the shifted previous solution exactly; where that linearisation is poor (a
steep load Jacobian, fast pitch), the full step can plan states the model never reaches.
Measured in the consistent physics (docs/results.md): an accepted step planned pitch rates
of 6e4 rad/s, the next QP was not finite, and the NMPC lost control. With ``line_search``
the step is halved until the L1 merit function at the current inputs falls below its value
at the linearisation point: the cost plus ``line_search_penalty`` times the violation of
the initial state, the shooting gaps, the terminal disc and the state set. This is the SQP's
backtracking with a penalty of its own; a full step that decreases the merit is taken
unchanged, with the full step's multipliers. Where the SQP takes its last trial, the RTI
stops: when none of the ``LINE_SEARCH_STEPS`` lengths 1, 1/2, ..., 1/128 decreases the
merit, the solve has failed and the NMPC falls back (``components.control.nmpc``,
"Fallback"). The merit is one compiled call (``_merit_function``), two per step when the
full step is taken.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Dict, NamedTuple, Optional

import numpy as np

from .. import caches
from ..vehicle.compiled import NumericFunction
from . import codegen, rti_kernel
from .nmpc_ocp import (FAILED, INFEASIBLE, ITERATION_LIMIT, NP, NU, NX, SOLVED, Layout, OcpConfig,
                       Solution, shooting_step)

DAQP_INF = 1.0e30               # DAQP's infinity (its bounds beyond it are absent)
DAQP_ACTIVE, DAQP_LOWER = 1, 2  # DAQP's constraint flags: in the working set, at the lower bound
SLACK_PROXIMAL = 1.0            # Hessian regularisation of each slack (module docstring)
COLD_START_ITER = 30            # SQP iterations of the RTI's first solve
LINE_SEARCH_STEPS = 8           # step lengths the line searches try: 1, 1/2, ..., 1/128
MERIT_PENALTY = 1.0e3           # weight of the constraint violation in the merit function
SOFT_ROWS = (2, 5)              # the state set's components: theta, q (``OcpConfig.pitch_max``)
_DAQP_STATUS = {-1: INFEASIBLE, -4: ITERATION_LIMIT}
DAQP_NOT_FINITE = rti_kernel.NOT_FINITE    # our flag: the QP's H or A not finite (never given to DAQP)


def _linearisation(c: OcpConfig):
    """The mapped shooting step with the held load and its Jacobians, as a ``casadi.Function``:
    (X (6, N), U (3, N), L (3, N)) -> (X_next (6, N), A (6, 6 N), B (6, 3 N), D (6, 3 N))."""
    import casadi
    F = shooting_step(dataclasses.replace(c, load_velocity=False))
    x, mu, load = casadi.SX.sym("x", NX), casadi.SX.sym("mu", NU), casadi.SX.sym("load", NP)
    xn = F(x, mu, load)
    # Dense outputs: the numeric call reads every entry (A has structural zeros).
    jac = [casadi.densify(casadi.jacobian(xn, v)) for v in (x, mu, load)]
    stage = casadi.Function("rti_stage", [x, mu, load], [xn, *jac],
                            ["x", "mu", "load"], ["x_next", "A", "B", "D"])
    return stage.map("rti_lin", "serial", c.N, [], [])


def line_search_penalty(c: OcpConfig) -> float:
    """The weight of the constraint violation in the RTI's line search: ``MERIT_PENALTY``, and
    at least twice ``soft_weight`` with the state set (an exact penalty must exceed the
    constraints' multipliers, and the slacks' price bounds those of the state set's rows)."""
    return max(MERIT_PENALTY, 2.0 * c.soft_weight if c.n_soft else 0.0)


def _merit_function(c: OcpConfig):
    """The merit function of :meth:`RtiOcp.merit`, with the penalty ``line_search_penalty``,
    at w with its shooting steps and stage loads (``stage_loads``, held over each stage) as
    one ``casadi.Function`` (w, x_hat, ref (N, 3), mu_prev, tau_E (N, 3), dtau_dnu (N, 9),
    nu_hat) -> phi: the RTI's line search evaluates it in one call (the numpy merit takes
    several times the RTI's feedback)."""
    import casadi
    N, lay = c.N, Layout(c.N, c.n_soft)
    F = shooting_step(dataclasses.replace(c, load_velocity=True))
    w, x_hat, mu_prev, nu_hat = (casadi.SX.sym(n, k) for n, k in
                                 (("w", c.n_w), ("x_hat", NX), ("mu_prev", NU), ("nu_hat", 3)))
    ref, tau_E, jac = casadi.SX.sym("ref", N, NP), casadi.SX.sym("tau_E", N, NP), casadi.SX.sym("dtau_dnu", N, 9)
    X = [w[list(lay.x[k])] for k in range(N + 1)]
    U = [w[list(lay.u[k])] for k in range(N)]
    s = w[int(lay.s)]
    J = c.terminal_weight * s
    violation = casadi.sum1(casadi.fabs(X[0] - x_hat))
    for k in range(N):
        x_next = F(X[k], U[k], tau_E[k, :].T, jac[k, :].T, nu_hat)
        violation += casadi.sum1(casadi.fabs(x_next - X[k + 1]))
        e = X[k + 1][:NP] - ref[k, :].T
        J += casadi.dot(casadi.DM(c.Q if k < N - 1 else c.P), e ** 2)
        dU = U[k] - (mu_prev if k == 0 else U[k - 1])
        J += casadi.dot(casadi.DM(c.R), U[k] ** 2) + casadi.dot(casadi.DM(c.R_delta), dU ** 2)
        if c.n_soft:
            sigma = w[list(lay.sigma[k])]
            J += c.soft_weight * casadi.sum1(sigma)
            violation += casadi.sum1(casadi.fmax(casadi.fabs(X[k + 1][list(SOFT_ROWS)])
                                                 - casadi.DM([c.pitch_max, c.pitch_rate_max]) - sigma, 0.0))
    e_N = X[N][:2] - ref[N - 1, :2].T
    violation += casadi.fmax(0.0, casadi.dot(e_N, e_N) - s - c.terminal_radius ** 2)
    return casadi.Function("rti_merit", [w, x_hat, ref, mu_prev, tau_E, jac, nu_hat],
                           [J + line_search_penalty(c) * violation],
                           ["w", "x_hat", "ref", "mu_prev", "tau_E", "dtau_dnu", "nu_hat"], ["phi"])


def _compiled(function, build):
    """``function`` loaded from the library ``build()`` compiles into the disk cache
    (``codegen``; a library that will not load is rebuilt once), with what ``build``
    returned; raises CodegenError."""
    import casadi
    for attempt in range(2):
        built = build()
        path = built.path if hasattr(built, "path") else built
        try:
            return casadi.external(function.name(), str(path)), built
        except RuntimeError as e:
            codegen.discard(path, str(e))
            if attempt:
                raise codegen.CodegenError(f"cannot load {path}: {e}") from e


def condense_numpy(A, B, D, gaps, G) -> np.ndarray:
    """The condensing recursion (module docstring) on G with G[0] set: the numpy path's, and
    the reference of the compiled one (``rti_kernel``)."""
    N = len(A)
    n_u = NU * N
    for k in range(N):
        G[k + 1] = A[k] @ G[k]
        G[k + 1, :, NU * k:NU * (k + 1)] = B[k]
        G[k + 1, :, n_u + NX + NU * k:n_u + NX + NU * (k + 1)] = D[k]
        G[k + 1, :, -1] += gaps[k]
    return G


@dataclasses.dataclass
class Prepared:
    """The preparation of one QP (module docstring): what the feedback needs."""

    w_bar: np.ndarray          # linearisation point
    loads: np.ndarray          # (N, 3) the stage loads it used
    ref: np.ndarray            # (N, 3) the reference r_1..r_N it used
    mu_prev: np.ndarray        # (3,)
    jac: Optional[np.ndarray]  # (N, 9) the load's velocity Jacobian it used (None: held loads)
    G: np.ndarray              # (N + 1, 6, 3 N + 6 + 3 N + 1): dx_k in [du, dx_0, dl, 1]
    YuW: np.ndarray            # (n_u, 3 N): Yu^T W, the pose rows of G's du columns weighted
    g_const: np.ndarray        # (nz,) gradient at zero deviations, less the pose term
    a_f: Optional[np.ndarray]  # (2,) d_bar of the terminal row (2 (p_bar_N - r_N))
    H: np.ndarray
    A: np.ndarray              # rows: terminal disc, then the state set's (4 N)
    lb: np.ndarray             # bounds on z (the feedback adds the rows')
    ub: np.ndarray
    xn: Optional[np.ndarray] = None     # (N, 6) the shooting steps F at w_bar (compiled path)
    block: Optional[np.ndarray] = None  # the compiled path's memory of all the above
    address: int = 0                    # and its address


class CompiledPrepared(Prepared):
    """A :class:`Prepared` of the compiled path: its arrays are views of the block
    (``rti_kernel.Kernel.view``), each made when first read (the feedback reads one or two;
    making all costs more than the rest of a step's Python)."""

    FIELDS = {"w_bar": "w_bar", "loads": "loads", "ref": "ref", "mu_prev": "mu_prev", "G": "G",
              "g_const": "g_const", "a_f": "d_bar", "H": "H", "A": "A", "lb": "lb", "ub": "ub"}

    def __init__(self, kernel, block: np.ndarray, address: int, jac: Optional[np.ndarray]):
        self._kernel, self.block, self.address, self.jac, self.YuW = kernel, block, address, jac, None
        self.xn = kernel.view(block, "xn")      # a field with a default: not read through __getattr__

    def __getattr__(self, name):        # a field not read yet
        if name not in CompiledPrepared.FIELDS:
            raise AttributeError(name)
        value = self._kernel.view(self.block, CompiledPrepared.FIELDS[name])
        setattr(self, name, value)
        return value


class RtiOcp:
    """The QP engine and the RTI / SQP solve for one :class:`OcpConfig` (``solver`` "rti" or
    "sqp"). The compiled linearisation is shared per process (``rti_ocp``); each controller
    makes its own :class:`RtiSolver` with the DAQP workspace.

    With ``codegen`` the QP's preparation and feedback run compiled (``rti_kernel``: the
    fast path, ``kernel`` set); ``compiled_step=False``, or no compiler, takes the numpy
    path, whose arithmetic the compiled one reproduces to rounding."""

    def __init__(self, config: OcpConfig, compiled_step: bool = True):
        import casadi
        self.config = c = config
        self.layout = Layout(c.N, c.n_soft)
        N = c.N
        self.n_u = NU * N
        self.soft_terminal = c.terminal == "soft"
        self.i_s = self.n_u if self.soft_terminal else None
        self.i_sigma = self.n_u + int(self.soft_terminal)
        self.n_sigma = c.n_soft
        self.nz = self.i_sigma + self.n_sigma
        self.n_rows = 1 + 2 * self.n_sigma
        self.soft_max = np.array([c.pitch_max, c.pitch_rate_max])
        # Constant parts of the Hessian: R on mu, R_delta on its differences (dmu_0 = mu_0 -
        # mu_prev), the slacks' regularisation; the cost J has no 1/2, the QP's 1/2 z'Hz has.
        Dm = np.eye(self.n_u) - np.eye(self.n_u, k=-NU)
        Rd = np.tile(c.R_delta, N)
        self.H_const = np.zeros((self.nz, self.nz))
        self.H_const[:self.n_u, :self.n_u] = 2.0 * (np.diag(np.tile(c.R, N)) + Dm.T @ (Rd[:, None] * Dm))
        diag = np.arange(self.n_u, self.nz)
        self.H_const[diag, diag] = SLACK_PROXIMAL
        self.R_grad = self.H_const[:self.n_u, :self.n_u]       # 2 (R + Dm' Rd Dm): gradient of u_bar
        self.Rd0 = 2.0 * np.array(c.R_delta)                   # gradient of mu_prev on du_0: -2 Rd0 mu_prev
        self.W = np.concatenate([np.tile(c.Q, N - 1), c.P])    # pose weights of stages 1..N
        self.cols_u = slice(0, self.n_u)
        self.cols_x0 = slice(self.n_u, self.n_u + NX)
        self.cols_l = slice(self.n_u + NX, 2 * self.n_u + NX)
        self.n_cols = 2 * self.n_u + NX + 1
        # w's index of each z (du, ds, dsigma): the bounds' multipliers in the NLP's layout.
        self._z_of_w = np.concatenate([self.layout.u.ravel(), [self.layout.s] if self.soft_terminal else [],
                                       self.layout.sigma.ravel()]).astype(int)
        self._G0 = np.zeros((N + 1, NX, self.n_cols))
        self._G0[0, :, self.cols_x0] = np.eye(NX)

        lin = _linearisation(c)
        self.compiled, self.codegen_error, self.kernel = False, None, None
        function = None
        if c.codegen:
            consts = {"H_const": self.H_const, "R_grad": self.R_grad, "Rd0": self.Rd0, "W": self.W,
                      "scalars": [c.terminal_weight, c.soft_weight, c.terminal_radius],
                      "soft_max": self.soft_max}
            try:
                source = codegen.generate_source([lin], "nmpc_rti")
                if compiled_step:
                    function, self.kernel = _compiled(lin, lambda: rti_kernel.Kernel(
                        source, N=N, n_sigma=self.n_sigma, soft_terminal=self.soft_terminal, consts=consts))
                else:
                    function, _ = _compiled(lin, lambda: codegen.library(source, "nmpc_rti"))
                self.compiled = True
            except codegen.CodegenError as e:
                self.codegen_error = str(e)
        if function is None:
            function = lin.expand() if isinstance(lin, casadi.Function) else lin
        self.function = function
        self._call = NumericFunction(function)
        self._merit_call = self._merit(c) if c.line_search else None

    def _merit(self, c: OcpConfig) -> NumericFunction:
        """The line search's merit function (``_merit_function``), compiled with ``codegen``,
        else in CasADi's virtual machine (``codegen_error`` says why, if the linearisation
        has not already)."""
        function = _merit_function(c)
        if c.codegen:
            try:
                source = codegen.generate_source([function], "nmpc_rti_merit")
                function, _ = _compiled(function, lambda: codegen.library(source, "nmpc_rti_merit"))
                return NumericFunction(function)
            except codegen.CodegenError as e:
                self.codegen_error = self.codegen_error or str(e)
        return NumericFunction(function.expand())

    def merit_at(self, w, x_hat, ref, mu_prev, tau_E, jac) -> float:
        """:meth:`merit` with the penalty ``line_search_penalty`` at w, with the stage loads of
        tau_E and the load Jacobian jac (None: held loads), in one compiled call
        (``line_search``)."""
        jac = np.zeros((self.config.N, 9)) if jac is None else jac
        return float(self._merit_call(w, x_hat, ref, mu_prev, tau_E, jac, x_hat[3:])[0][0])

    # -- linearisation and condensing --------------------------------------------------------
    def linearise(self, w_bar, loads):
        """(X_next (N, 6), A (N, 6, 6), B (N, 6, 3), D (N, 6, 3)) at w_bar with the held
        stage loads (N, 3)."""
        lay, N = self.layout, self.config.N
        X, U = lay.states(w_bar), lay.controls(w_bar)
        # Row-major (N, 6) is column-major (6, N), as CasADi stores it.
        xn, A, B, D = self._call(X[:N].ravel(), U.ravel(), loads.ravel())
        # (6, 6 N): block k is columns 6k..6k+5.
        return (xn.T, A.reshape(NX, N, NX).transpose(1, 0, 2), B.reshape(NX, N, NU).transpose(1, 0, 2),
                D.reshape(NX, N, NP).transpose(1, 0, 2))

    def rollout(self, x_hat, tau_E, jac) -> np.ndarray:
        """The cold guess: mu = 0 and the states the model gives for it from x_hat (no gaps)."""
        lay, N = self.layout, self.config.N
        w = lay.pack(np.repeat(x_hat[None, :], N + 1, axis=0), np.zeros((N, NU)))
        for k in range(N):          # stage k's state is final once stages < k are
            loads = self.stage_loads(w, tau_E, jac, x_hat[3:])
            w[lay.x[k + 1]] = self.linearise(w, loads)[0][k]
        return w

    def stage_loads(self, w_bar, tau_E, jac, nu_hat):
        """The load of each stage at the linearisation point's velocity (module docstring)."""
        if jac is None:
            return np.array(tau_E, dtype=float)
        nu = self.layout.states(w_bar)[:-1, 3:]
        return tau_E + np.einsum("kij,kj->ki", jac.reshape(-1, 3, 3), nu - nu_hat)

    def prepare(self, w_bar, ref, tau_E, mu_prev, jac=None, nu_hat=None, lam_f: float = 0.0,
                lin=None) -> Prepared:
        """Linearise at w_bar with these parameters (or take ``lin``, :meth:`linearise`'s
        result there; the compiled path linearises itself), condense, assemble H and the
        constant parts of the gradient and the rows (module docstring)."""
        if self.kernel is not None:
            return self._prepare_compiled(w_bar, ref, tau_E, mu_prev, jac, nu_hat, lam_f)
        c, lay, N = self.config, self.layout, self.config.N
        loads = self.stage_loads(w_bar, tau_E, jac, nu_hat)
        xn, A, B, D = self.linearise(w_bar, loads) if lin is None else lin
        if jac is not None:       # the load's dependence on the stage's velocity
            A = A.copy()
            A[:, :, 3:] += np.einsum("kil,klj->kij", D, jac.reshape(-1, 3, 3))
        X = lay.states(w_bar)
        gaps = xn - X[1:]
        G = condense_numpy(A, B, D, gaps, self._G0.copy())
        Yu = G[1:, :NP, self.cols_u].reshape(NP * N, self.n_u)
        YuW = (Yu * self.W[:, None]).T
        H = self.H_const.copy()
        H[:self.n_u, :self.n_u] += 2.0 * (YuW @ Yu)
        U = lay.controls(w_bar).ravel()
        g_const = np.zeros(self.nz)
        g_const[:self.n_u] = self.R_grad @ U
        g_const[:NU] -= self.Rd0 * mu_prev
        lb = np.full(self.nz, -DAQP_INF)
        ub = np.full(self.nz, DAQP_INF)
        lb[:self.n_u] = -1.0 - U
        ub[:self.n_u] = 1.0 - U
        rows = np.zeros((self.n_rows, self.nz))
        # Terminal disc |p_N - r_N|^2 - s <= rho^2, linearised at p_bar_N and the reference.
        d_bar = X[N, :2] - ref[N - 1, :2]
        Gn = G[N, :2, self.cols_u]
        rows[0, :self.n_u] = 2.0 * d_bar @ Gn
        H[:self.n_u, :self.n_u] += 2.0 * max(lam_f, 0.0) * (Gn.T @ Gn)
        if self.soft_terminal:
            s_bar = w_bar[lay.s]
            rows[0, self.i_s] = -1.0
            g_const[self.i_s] = c.terminal_weight
            lb[self.i_s] = -s_bar
        if self.n_sigma:
            sigma_bar = w_bar[lay.sigma].ravel()
            g_const[self.i_sigma:] = c.soft_weight
            lb[self.i_sigma:] = -sigma_bar
            # Rows per stage k = 1..N and component i: +x - sigma <= max, -x - sigma <= max.
            Gs = G[1:, SOFT_ROWS, self.cols_u]                    # (N, 2, n_u)
            n = self.n_sigma
            rows[1:1 + n, :self.n_u] = Gs.reshape(n, self.n_u)
            rows[1 + n:, :self.n_u] = -Gs.reshape(n, self.n_u)
            rows[1:1 + n, self.i_sigma:] = -np.eye(n)
            rows[1 + n:, self.i_sigma:] = -np.eye(n)
        return Prepared(w_bar=np.array(w_bar), loads=loads, ref=np.array(ref), mu_prev=np.array(mu_prev),
                        jac=None if jac is None else np.array(jac), G=G, YuW=YuW, g_const=g_const, a_f=d_bar,
                        H=H, A=rows, lb=lb, ub=ub)

    def _prepare_compiled(self, w_bar, ref, tau_E, mu_prev, jac, nu_hat, lam_f) -> Prepared:
        """:meth:`prepare` by ``rti_kernel``: the Prepared's arrays are views of one block."""
        block, address, flag = self.kernel.prepare(w_bar, tau_E, jac, nu_hat, ref, mu_prev, lam_f)
        prep = CompiledPrepared(self.kernel, block, address, None if jac is None else np.array(jac))
        if flag < 0:                # no matrices computed: the QP fails as one not finite
            prep.H[...] = np.nan
        return prep

    def qp_vectors(self, prep: Prepared, x_hat, ref, loads, mu_prev):
        """DAQP's data at the new inputs: (gradient, upper and lower bounds of [z, rows], the
        affine part of the predicted states (N + 1, 6))."""
        if prep.block is not None:
            return self.kernel.feedback(prep.address, x_hat, loads, ref, mu_prev)
        g, b_up, aff = self.qp_data(prep, x_hat, ref, loads, mu_prev)
        return (g, np.concatenate([prep.ub, b_up]), np.concatenate([prep.lb, np.full(self.n_rows, -DAQP_INF)]),
                aff)

    def qp_data(self, prep: Prepared, x_hat, ref, loads, mu_prev):
        """The QP's gradient and row bounds at the new inputs, and the affine part of the
        predicted states (N + 1, 6) (module docstring, "feedback")."""
        if prep.block is not None:
            g, b_up, _, aff = self.kernel.feedback(prep.address, x_hat, loads, ref, mu_prev)
            return g, b_up[self.nz:], aff
        c, lay, N = self.config, self.layout, self.config.N
        X = lay.states(prep.w_bar)
        delta = np.empty(self.n_cols - self.n_u)
        delta[:NX] = x_hat - X[0]
        delta[NX:-1] = (loads - prep.loads).ravel()
        delta[-1] = 1.0
        G2 = prep.G.reshape(-1, self.n_cols)                    # 2-D views: one BLAS call each
        aff = (G2[:, self.n_u:] @ delta).reshape(N + 1, NX)
        d_ref = ref - prep.ref
        e = (X[1:, :NP] + aff[1:, :NP] - ref).ravel()           # the pose errors at du = 0
        g = prep.g_const.copy()
        g[:self.n_u] += 2.0 * (prep.YuW @ e)
        g[:NU] -= self.Rd0 * (mu_prev - prep.mu_prev)
        b_up = np.empty(self.n_rows)
        d_bar = prep.a_f
        s_bar = prep.w_bar[lay.s] if self.soft_terminal else 0.0
        b_up[0] = (c.terminal_radius ** 2 + s_bar - d_bar @ d_bar
                   - 2.0 * d_bar @ (aff[N, :2] - d_ref[N - 1, :2]))
        if self.n_sigma:
            n = self.n_sigma
            sigma_bar = prep.w_bar[lay.sigma].ravel()
            x_soft = (X[1:, SOFT_ROWS] + aff[1:, SOFT_ROWS]).ravel()
            limit = np.tile(self.soft_max, N)
            b_up[1:1 + n] = limit - x_soft + sigma_bar
            b_up[1 + n:] = limit + x_soft + sigma_bar
        return g, b_up, aff

    def expand(self, prep: Prepared, z, aff) -> np.ndarray:
        """The new iterate w_bar + dw from the QP's solution z."""
        if prep.block is not None:
            return self.kernel.expand(prep.address, z, None, aff)[0]
        lay = self.layout
        dx = aff + (prep.G.reshape(-1, self.n_cols)[:, :self.n_u] @ z[:self.n_u]).reshape(aff.shape)
        w = prep.w_bar.copy()
        w[lay.x] += dx
        w[lay.u] += z[:self.n_u].reshape(-1, NU)
        if self.soft_terminal:
            w[lay.s] = max(w[lay.s] + z[self.i_s], 0.0)
        if self.n_sigma:
            w[lay.sigma] = np.maximum(w[lay.sigma] + z[self.i_sigma:].reshape(-1, 2), 0.0)
        return w

    def expand_with_multipliers(self, prep: Prepared, z, lam, aff):
        """(w, lam_x, lam_g): :meth:`expand` and :meth:`multipliers` together."""
        if prep.block is not None:
            return self.kernel.expand(prep.address, z, lam, aff)
        return (self.expand(prep, z, aff), *self.multipliers(lam))

    def merit(self, w, x_next, x_hat, ref, mu_prev, penalty: float = MERIT_PENALTY) -> float:
        """The L1 exact-penalty merit function of the SQP's line search: the cost plus
        ``penalty`` times the constraint violation (the initial state, the shooting gaps
        ``x_next`` - x_{k+1}, the terminal disc, the state set)."""
        c, lay, N = self.config, self.layout, self.config.N
        X, U = lay.states(w), lay.controls(w)
        e = X[1:, :NP] - ref
        dU = U - np.vstack([mu_prev, U[:-1]])
        s = w[lay.s]
        J = (float(np.sum(self.W * e.ravel() ** 2)) + float(np.sum(np.array(c.R) * U ** 2))
             + float(np.sum(np.array(c.R_delta) * dU ** 2)) + c.terminal_weight * s)
        violation = float(np.sum(np.abs(X[0] - x_hat)) + np.sum(np.abs(x_next - X[1:])))
        violation += max(0.0, float(e[-1, :2] @ e[-1, :2]) - s - c.terminal_radius ** 2)
        if self.n_sigma:
            sigma = w[lay.sigma]
            J += c.soft_weight * float(np.sum(sigma))
            violation += float(np.sum(np.maximum(np.abs(X[1:, SOFT_ROWS]) - self.soft_max - sigma, 0.0)))
        return J + penalty * violation

    def multipliers(self, lam: np.ndarray):
        """DAQP's multipliers [bounds of z, rows] as the NLP's (lam_x, lam_g) (``nmpc_ocp``
        layout; the shooting rows' are not computed and read 0)."""
        c = self.config
        lam_x = np.zeros(c.n_w)
        lam_x[self._z_of_w] = lam[:self.nz]
        lam_g = np.zeros(c.n_g)
        lam_g[NX * (c.N + 1):] = lam[self.nz:]
        return lam_x, lam_g

    def active_set(self, lam_x, lam_g) -> np.ndarray:
        """DAQP's initial working set from NLP-layout multipliers (nonzero: active; negative:
        at its lower bound)."""
        if self.kernel is not None:
            return self.kernel.active_set(lam_x, lam_g)
        lam = np.concatenate([lam_x[self._z_of_w], lam_g[NX * (self.config.N + 1):]])
        return ((lam != 0.0) * DAQP_ACTIVE | (lam < 0.0) * DAQP_LOWER).astype(np.int32)


class Step(NamedTuple):
    """One QP step (``RtiSolver._step``): its status and, when solved, the QP's solution z
    and multipliers lam, the affine part of the predicted states, the new iterate w and its
    multipliers in the NLP's layout."""

    status: int
    z: Optional[np.ndarray] = None
    lam: Optional[np.ndarray] = None
    aff: Optional[np.ndarray] = None
    w: Optional[np.ndarray] = None
    lam_x: Optional[np.ndarray] = None
    lam_g: Optional[np.ndarray] = None
    iterations: int = 0


class DaqpModel:
    """DAQP through the daqp package (the engine without ``rti_kernel.Qp``), in ``Qp``'s
    terms: ``load(H, A)`` (set up on the first), ``solve(f, bupper, blower, sense)``."""

    def __init__(self, nz: int, n_rows: int):
        import daqp
        self._model = daqp.Model()
        self._ready = False
        self.nz, self.n_rows = nz, n_rows

    def load(self, prep: "Prepared") -> int:
        H, A = prep.H, prep.A
        if not (np.all(np.isfinite(H)) and np.all(np.isfinite(A))):
            return DAQP_NOT_FINITE
        if not self._ready:
            b = np.full(self.nz + self.n_rows, DAQP_INF)
            flag = self._model.setup(H, np.zeros(self.nz), A, b, -b, np.zeros(b.size, dtype=np.int32))[0]
            if flag < 0:
                return int(flag)
            self._ready = True
        flag = self._model.update(H=H, A=A)
        return 1 if flag is None or flag >= 0 else int(flag)

    def solve(self, f, bupper, blower, sense):
        self._model.update(f=f, bupper=bupper, blower=blower, sense=np.array(sense, dtype=np.int32))
        z, _, exitflag, info = self._model.solve()
        z, lam = np.asarray(z, dtype=float), np.asarray(info["lam"], dtype=float)
        if exitflag == 1 and not (np.all(np.isfinite(z)) and np.all(np.isfinite(lam))):
            exitflag = DAQP_NOT_FINITE
        return z, lam, int(exitflag), int(info["iterations"])

    def iter_limit(self, n: int) -> None:
        settings = self._model.settings
        settings["iter_limit"] = n
        self._model.settings = settings

    def close(self) -> None:
        pass


class Deferred(NamedTuple):
    """The arguments of a preparation recorded by :meth:`RtiSolver.prepare` and made in the
    feedback (``RtiOcp.prepare``'s, in its order)."""

    w_bar: np.ndarray
    ref: np.ndarray
    tau_E: np.ndarray
    mu_prev: np.ndarray
    jac: np.ndarray
    nu_hat: np.ndarray
    lam_f: float


class RtiSolver:
    """One controller's RTI / SQP solver: the shared :class:`RtiOcp`, its own DAQP workspace
    (in C through ``rti_kernel.Qp`` on the compiled path, else the daqp package's) and the
    prepared QP (module docstring). ``solve`` has ``TrackingOcp.solve``'s contract."""

    def __init__(self, ocp: RtiOcp):
        self.ocp = ocp
        self.config = ocp.config
        self.layout = ocp.layout
        self.compiled, self.codegen_error = ocp.compiled, ocp.codegen_error
        self._qp_in_c = ocp.kernel is not None and ocp.kernel.qp_in_c
        self._engine = None
        self.prepared: Optional[Prepared] = None
        self.deferred: Optional[Deferred] = None   # a preparation's arguments, made in the feedback
        self._prepared_H = None     # the Prepared whose H and A DAQP holds
        self.prepare_time = 0.0

    def engine(self):
        """The DAQP workspace (made when first needed, and after :meth:`_discard`)."""
        if self._engine is None:
            ocp = self.ocp
            self._engine = (rti_kernel.Qp(ocp.kernel) if self._qp_in_c else DaqpModel(ocp.nz, ocp.n_rows))
        return self._engine

    def _load(self, prep: Prepared) -> int:
        """H and A into DAQP (its factorisation: the preparation's part of the QP); DAQP's
        exit flag of it (negative: H not positive definite or DAQP refusing the data, or not
        finite, and the workspace is replaced)."""
        if self._prepared_H is prep:
            return 1
        flag = self.engine().load(prep)
        if flag < 0:
            self._discard()
            return flag
        self._prepared_H = prep
        return 1

    def prepare(self, w_bar, ref, tau_E, mu_prev, jac=None, nu_hat=None, lam_f: float = 0.0) -> None:
        """The preparation for the next solve at w_bar with the predicted parameters. With a
        load Jacobian it is only recorded: the next estimate's Jacobian almost never equals
        the predicted one, and then the feedback prepares on the new inputs anyway
        (:meth:`prepared_for`); when it does, the feedback makes this very preparation, so
        the result is the same either way and the step does not pay for a discarded one."""
        self.discard_preparation()
        if jac is not None:
            self.deferred = Deferred(w_bar, ref, tau_E, mu_prev, jac, nu_hat, lam_f)
            return
        t0 = time.perf_counter()
        self.prepared = self.ocp.prepare(w_bar, ref, tau_E, mu_prev, jac, nu_hat, lam_f)
        self._load(self.prepared)
        self.prepare_time = time.perf_counter() - t0

    def discard_preparation(self) -> None:
        """No preparation for the next solve (it prepares on its own inputs)."""
        self.prepared, self.deferred, self.prepare_time = None, None, 0.0

    @staticmethod
    def prepared_for(prep: Prepared, w0, jac) -> bool:
        """Whether the feedback on ``prep`` is the RTI step at w0 with the load Jacobian jac
        (module docstring, "Preparation and feedback"): the same linearisation point and the
        same Jacobian. The feedback corrects the QP's vectors for the new estimate, reference
        and loads; the Jacobian enters its matrices (A_k + D_k J_k), and a velocity-dependent
        preview's changes with the estimate each step (``components.dswp``), so a preparation
        made with another one is redone on the new inputs."""
        if not np.array_equal(prep.w_bar, w0):
            return False
        if prep.jac is None or jac is None:
            return prep.jac is None and jac is None
        return np.array_equal(prep.jac, jac)

    def _qp(self, prep: Prepared, x_hat, ref, loads, mu_prev, sense):
        """One QP at the new inputs: (z, lam, exitflag, aff, iterations); a warm start that
        fails is retried cold once (from a fresh workspace). The compiled path forms the
        QP's data and solves it in one call (``rti_kernel.Qp.feedback``)."""
        fused = self._qp_in_c and prep.block is not None
        aff = None
        if not fused:
            g, ub, lb, aff = self.ocp.qp_vectors(prep, x_hat, ref, loads, mu_prev)
        iterations = 0
        for start in (sense, None):
            if start is None:
                if not sense.any():
                    break
                start = np.zeros_like(sense)
            exitflag = self._load(prep)
            if exitflag < 0:               # the QP's data itself is refused: no retry helps
                return None, None, exitflag, aff, iterations
            if fused:
                z, lam, exitflag, aff, n = self._engine.feedback(prep, x_hat, loads, ref, mu_prev, start)
            else:
                z, lam, exitflag, n = self._engine.solve(g, ub, lb, start)
            iterations += n
            if exitflag == 1:
                break
            self._discard()
        return z, lam, exitflag, aff, iterations

    def _discard(self) -> None:
        """A fresh DAQP workspace: one that ended a solve without an optimum is not reused
        (its factorisations are not those of the next QP's data)."""
        if self._engine is not None:
            self._engine.close()
        self._engine = None
        self._prepared_H = None

    def _step(self, prep: Prepared, x_hat, ref, tau_E, mu_prev, jac, lam_x, lam_g) -> "Step":
        """One QP at prep's point and the new inputs, and the iterate it gives. With DAQP in C
        the whole feedback is one compiled call (``rti_kernel.Qp.step``: the same numbers as
        the separate calls); a QP it fails is solved again by them (the retry from a cold
        start, a fresh workspace)."""
        ocp = self.ocp
        loads = ocp.stage_loads(prep.w_bar, tau_E, jac, x_hat[3:])
        if self._qp_in_c and prep.block is not None and self._load(prep) == 1:
            done = self._engine.step(prep, x_hat, loads, ref, mu_prev, lam_x, lam_g)
            if done is not None:
                return Step(SOLVED, *done)
            self._discard()
        z, lam, exitflag, aff, iterations = self._qp(prep, x_hat, ref, loads, mu_prev,
                                                     ocp.active_set(lam_x, lam_g))
        if exitflag != 1:
            return Step(_DAQP_STATUS.get(int(exitflag), FAILED), iterations=iterations)
        return Step(SOLVED, z, lam, aff, *ocp.expand_with_multipliers(prep, z, lam, aff), iterations)

    def _sqp(self, w, x_hat, ref, tau_E, mu_prev, jac, lam_x, lam_g, max_iter):
        """SQP steps from w to convergence (module docstring, "SQP"), each step shortened by
        backtracking until the merit function decreases: (w, lam_x, lam_g, status, steps)."""
        ocp, c = self.ocp, self.config
        nu_hat = x_hat[3:]
        i_f = NX * (c.N + 1)            # the terminal row's multiplier in lam_g

        def at(w, lam_f):
            """x_next at w and what the QP there needs: the compiled path prepares the whole
            QP (its linearisation gives x_next; an accepted step's is the next QP's), the
            numpy path linearises."""
            if ocp.kernel is not None:
                prep = ocp.prepare(w, ref, tau_E, mu_prev, jac, nu_hat, lam_f)
                return prep.xn, prep
            lin = ocp.linearise(w, ocp.stage_loads(w, tau_E, jac, nu_hat))
            return lin[0], lin
        x_next, here = at(w, lam_g[i_f])
        phi = ocp.merit(w, x_next, x_hat, ref, mu_prev)
        dz = np.inf
        for steps in range(max_iter + 1):
            gap = max(float(np.max(np.abs(x_next - self.layout.states(w)[1:]))),
                      float(np.max(np.abs(self.layout.states(w)[0] - x_hat))))
            if dz <= c.tol_du and gap <= c.tol:
                return w, lam_x, lam_g, SOLVED, steps
            if steps == max_iter:
                break
            prep = here if isinstance(here, Prepared) else ocp.prepare(w, ref, tau_E, mu_prev, jac, nu_hat,
                                                                       lam_g[i_f], lin=here)
            step = self._step(prep, x_hat, ref, tau_E, mu_prev, jac, lam_x, lam_g)
            if step.status != SOLVED:
                return w, lam_x, lam_g, step.status, steps + 1
            z, aff, lam_x, lam_g = step.z, step.aff, step.lam_x, step.lam_g
            dz = max(float(np.max(np.abs(z))), float(np.max(np.abs(aff[0]))))
            t = 1.0
            for _ in range(LINE_SEARCH_STEPS):
                w_try = step.w if t == 1.0 else ocp.expand(prep, t * z, t * aff)
                x_try, here = at(w_try, lam_g[i_f])
                phi_try = ocp.merit(w_try, x_try, x_hat, ref, mu_prev)
                if phi_try < phi:
                    break
                t *= 0.5
            w, x_next, phi = w_try, x_try, phi_try
        return w, lam_x, lam_g, ITERATION_LIMIT, max_iter

    def _shortened(self, prep: Prepared, step: "Step", x_hat, ref, tau_E, mu_prev, jac) -> Optional[np.ndarray]:
        """The RTI's step from prep's linearisation point halved until the merit function
        falls below the point's (module docstring, "Line search"): the iterate (the full
        step's when it decreases the merit), or None when no length tried decreases it."""
        ocp = self.ocp
        phi = ocp.merit_at(prep.w_bar, x_hat, ref, mu_prev, tau_E, jac)
        t, w = 1.0, step.w
        for i in range(LINE_SEARCH_STEPS):
            if i:
                t *= 0.5
                w = ocp.expand(prep, t * step.z, t * step.aff)
            if ocp.merit_at(w, x_hat, ref, mu_prev, tau_E, jac) < phi:
                return w
        return None

    def solve(self, x_hat, ref, tau_E, mu_prev, w0, lam_x0, lam_g0, dtau_dnu=None) -> Solution:
        """RTI: one step from w0 (the shifted previous solution, not re-anchored at x_hat),
        with the preparation made for it when there is one; SQP (or the RTI's first solve,
        ``w0`` None): steps to convergence. Never raises on solver failure."""
        c = self.config
        x_hat = np.asarray(x_hat, dtype=float)
        ref = np.asarray(ref, dtype=float)
        tau_E = np.asarray(tau_E, dtype=float)
        mu_prev = np.asarray(mu_prev, dtype=float)
        jac = None if dtau_dnu is None else np.asarray(dtau_dnu, dtype=float).reshape(c.N, 9)
        t0 = time.perf_counter()
        lam_x, lam_g = np.array(lam_x0, dtype=float), np.array(lam_g0, dtype=float)
        if c.solver == "rti" and w0 is not None:
            w0 = np.asarray(w0, dtype=float)
            prep, extra = self.prepared, self.prepare_time
            if prep is None or not self.prepared_for(prep, w0, jac):
                d = self.deferred
                if d is not None and np.array_equal(d.w_bar, w0) and np.array_equal(d.jac, jac):
                    prep = self.ocp.prepare(*d)
                else:
                    prep = self.ocp.prepare(w0, ref, tau_E, mu_prev, jac, x_hat[3:], lam_g[NX * (c.N + 1)])
                extra = 0.0
            step = self._step(prep, x_hat, ref, tau_E, mu_prev, jac, lam_x, lam_g)
            status = step.status
            w = step.w
            if status == SOLVED and c.line_search:
                w = self._shortened(prep, step, x_hat, ref, tau_E, mu_prev, jac)
                status = SOLVED if w is not None else FAILED
            if status == SOLVED:
                lam_x, lam_g = step.lam_x, step.lam_g
            else:
                w = w0
            steps, total = 1, time.perf_counter() - t0 + extra
        else:
            max_iter = c.max_iter if c.solver == "sqp" else COLD_START_ITER
            start = self.ocp.rollout(x_hat, tau_E, jac) if w0 is None else np.asarray(w0, dtype=float)
            w, lam_x, lam_g, status, steps = self._sqp(start,
                                                       x_hat, ref, tau_E, mu_prev, jac, lam_x, lam_g, max_iter)
            total = time.perf_counter() - t0
        if not np.all(np.isfinite(w)):
            status, w = FAILED, self.ocp.rollout(x_hat, np.zeros_like(tau_E), None)
        return Solution(w, lam_x, lam_g, status, "solved" if status == SOLVED else "failed",
                        steps, total)


_CACHE: Dict[OcpConfig, RtiOcp] = caches.shared({})


def rti_ocp(config: OcpConfig) -> RtiOcp:
    """The shared engine of ``config`` (built once per process)."""
    ocp = _CACHE.get(config)
    if ocp is None:
        ocp = RtiOcp(config)
        _CACHE[config] = ocp
    return ocp
