"""NMPC (paper, Section "NMPC Formulation"): the shooting model against the vehicle, the
optimal plan against an independent linear-quadratic solution, the preview switch, the
warm-start shift, the fallbacks, state restore and bad input."""
import json

import numpy as np
import pytest

from components.control import nmpc_ocp
from components.control.cpd import PREVIOUS_GAINS, CascadedPD
from components.control.nmpc import NMPC
from components.control.nmpc_ocp import Layout, OcpConfig, shooting_step
from components.parameters import TABLE_II
from components.vehicle.model import Vehicle

X0 = np.array([50.0, 8.0, 0.0, 0.0, 0.0, 0.0])


def horizon(rows, start=X0[:3], slope=(0.0, 0.0, 0.0)):
    """Reference rows k = 0..rows-1: start + k slope."""
    return (np.asarray(start) + np.arange(rows)[:, None] * np.asarray(slope)).ravel()


def inputs(x_hat=X0, ref=None, tau_pred=None, valid=1.0, rows=51):
    out = {"x_hat": np.asarray(x_hat, dtype=float),
           "x_ref_horizon": horizon(rows) if ref is None else np.asarray(ref, dtype=float)}
    if tau_pred is not None:
        out["tau_pred"] = np.asarray(tau_pred, dtype=float).ravel()
        out["preview_valid"] = np.array([valid])
    return out


def vehicle_step(x, mu, tau_E, params=TABLE_II):
    v = Vehicle(x0=x, sigma=np.zeros(6), params=params)
    v.advance(0.0, 0.1, {"mu": mu, "tau_E": tau_E})
    return v.state


# -- the model inside ------------------------------------------------------------------------

def test_shooting_step_is_the_vehicle_step_with_thrust_scaling():
    """F(x, mu, tau_E) with the vehicle's 10 sub-steps is the Vehicle component's step:
    tau = B_mu mu (thrusters) and the load held over the step."""
    F = shooting_step(OcpConfig(n_substeps=10))
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = X0 + rng.normal(scale=[0.5, 0.5, 0.2, 0.3, 0.3, 0.3])
        mu = rng.uniform(-1, 1, 3)
        tau_E = rng.normal(scale=[30.0, 30.0, 3.0])
        np.testing.assert_allclose(F(x, mu, tau_E).full().ravel(), vehicle_step(x, mu, tau_E),
                                   rtol=1e-12, atol=1e-12)


def test_shooting_step_converges_as_rk4_to_the_vehicle_integration():
    """The paper's single RK4 step over dt, and two, against the vehicle's 10 sub-steps at
    full thrust and a large load (velocities keep their sign over the step, so the ODE is
    smooth): halving the step divides the error by 2^3.5..2^5 (fourth order, still
    approaching its asymptotic 16 at this large step), and the single-step pose error is of
    the order of a millimetre (and a few mrad in pitch, whose dynamics are the fastest)."""
    x = np.array([50.0, 8.0, 0.1, 0.5, -0.4, 0.6])
    mu, tau_E = [1.0, -1.0, 1.0], [60.0, -80.0, 5.0]
    exact = vehicle_step(x, mu, tau_E)
    errors = [np.abs(shooting_step(OcpConfig(n_substeps=n))(x, mu, tau_E).full().ravel() - exact)
              for n in (1, 2)]
    ratio = np.linalg.norm(errors[0]) / np.linalg.norm(errors[1])
    assert 2.0 ** 3.5 < ratio < 2.0 ** 5
    assert np.all(errors[0][:2] < 1e-3) and errors[0][2] < 5e-3


# -- the optimal plan ------------------------------------------------------------------------

def lq_plan(params, Q, P, R, Rd, N, x0, ref, tau_E, mu_prev):
    """Independent solution: the vehicle's step linearised by finite differences about rest
    (an equilibrium when W = B) and the same quadratic cost, minimised in closed form over
    the stacked controls (no constraints active)."""
    xe = X0.copy()
    eps = 1e-6
    f0 = vehicle_step(xe, np.zeros(3), np.zeros(3), params)
    A = np.column_stack([(vehicle_step(xe + eps * e, np.zeros(3), np.zeros(3), params) - f0) / eps
                         for e in np.eye(6)])
    B = np.column_stack([(vehicle_step(xe, eps * e, np.zeros(3), params) - f0) / eps for e in np.eye(3)])
    E = np.column_stack([(vehicle_step(xe, np.zeros(3), eps * e, params) - f0) / eps for e in np.eye(3)])
    # x_k - xe = S_k dx0 + sum_j G_kj u_j + sum_j H_kj tau_j
    n_u = 3 * N
    rows_e, rhs_e, weights = [], [], []
    M_u = np.zeros((6, n_u))
    c = x0 - xe
    for k in range(N):
        M_u = A @ M_u
        M_u[:, 3 * k:3 * k + 3] += B
        c = A @ c + E @ tau_E[k]
        W = P if k == N - 1 else Q
        rows_e.append(M_u[:3].copy())
        rhs_e.append(ref[k + 1] - xe[:3] - c[:3])
        weights.append(W)
    # Least squares: sum ||sqrt(W)(G u - r)||^2 + ||sqrt(R) u||^2 + ||sqrt(Rd) D u - d||^2
    blocks, targets = [], []
    for G, r, W in zip(rows_e, rhs_e, weights):
        blocks.append(np.sqrt(W)[:, None] * G)
        targets.append(np.sqrt(W) * r)
    blocks.append(np.kron(np.eye(N), np.diag(np.sqrt(R))))
    targets.append(np.zeros(n_u))
    D = np.eye(N) - np.eye(N, k=-1)
    blocks.append(np.kron(D, np.diag(np.sqrt(Rd))))
    d = np.zeros(n_u)
    d[:3] = np.sqrt(Rd) * mu_prev
    targets.append(d)
    u, *_ = np.linalg.lstsq(np.vstack(blocks), np.concatenate(targets), rcond=None)
    return u.reshape(N, 3)


@pytest.mark.parametrize("solver", ["ipopt", "sqpmethod", "rti", "sqp"])
def test_small_signal_plan_is_the_linear_quadratic_optimum(solver):
    """Limit case: a neutrally buoyant vehicle without quadratic drag, millimetre offsets,
    a moving reference, a varying load preview and a previous control: the NMPC's whole plan
    equals the LQ optimum of the linearised vehicle with the paper's cost (distinct weights
    per DoF and for Q / P / R / R_delta, so that no index or weight can be swapped)."""
    params = TABLE_II.with_(W=TABLE_II.B, X_uu=0.0, Z_ww=0.0, M_qq=0.0)
    N = 8
    Q, P, R, Rd = (np.array(v) for v in ([200.0, 300.0, 400.0], [900.0, 700.0, 500.0],
                                         [1.0, 2.0, 3.0], [4.0, 0.5, 2.0]))
    c = NMPC(N=N, Q=Q, P=P, R=R, R_delta=Rd, solver=solver, n_substeps=10, tol=1e-10,
             tol_du=1e-9, max_iter=200, params=params, timing=False, codegen=False)
    x0 = X0 + np.array([1e-3, -2e-3, 1e-3, 1e-3, 0.0, -1e-3])
    ref = (X0[:3] + np.arange(N + 1)[:, None] * np.array([2e-4, -1e-4, 1e-4]))
    tau_E = np.column_stack([0.1 * np.sin(np.arange(N)), 0.05 * np.cos(np.arange(N)), 0.01 * np.ones(N)])
    mu_prev = np.array([2e-3, -1e-3, 1e-3])
    state = c.get_state()
    state["mu_prev"] = mu_prev.tolist()
    c.set_state(state)
    out = c.output(0.0, inputs(x0, ref.ravel(), tau_E))
    assert out["stats"][2] == nmpc_ocp.SOLVED
    _, U, _ = c.prediction(0.0, inputs(x0, ref.ravel(), tau_E))
    U_lq = lq_plan(params, Q, P, R, Rd, N, x0, ref, tau_E, mu_prev)
    assert np.abs(U).max() > 1e-3
    np.testing.assert_allclose(U, U_lq, atol=2e-3 * np.abs(U_lq).max())
    np.testing.assert_allclose(out["mu"], U_lq[0], atol=2e-3 * np.abs(U_lq).max())


@pytest.mark.slow
def test_plan_obeys_the_vehicle_and_the_input_bounds():
    """A reference 2 m ahead and 1 m up: the controls saturate, stay in [-1, 1], and the
    predicted states are the vehicle's own steps under them (the vehicle's 10 RK4 sub-steps
    in the model, so that the two integrations agree to rounding)."""
    c = NMPC(timing=False, n_substeps=10, codegen=False)
    given = inputs(ref=horizon(51, start=X0[:3] + [2.0, -1.0, 0.0]))
    out = c.output(0.0, given)
    X, U, status = c.prediction(0.0, given)
    assert status == nmpc_ocp.SOLVED == out["stats"][2]
    assert np.all(np.abs(U) <= 1.0 + 1e-7)            # IPOPT relaxes bounds by 1e-8
    assert np.all(np.abs(out["mu"]) <= 1.0)            # the applied control exactly
    assert np.isclose(U[0, 0], 1.0, atol=1e-6) and np.isclose(U[0, 1], -1.0, atol=1e-6)
    np.testing.assert_allclose(out["mu"], U[0], atol=1e-7)
    np.testing.assert_allclose(X[0], X0, atol=1e-9)
    for k in range(c.N):
        np.testing.assert_allclose(X[k + 1], vehicle_step(X[k], U[k], np.zeros(3)), atol=1e-7)
    np.testing.assert_allclose(out["eta_end"], X[-1, :3], atol=1e-12)


@pytest.mark.parametrize("terms", [{"munk": "relative"}, {"drag": "relative"},
                                   {"munk": "relative", "drag": "relative", "wave_inertia": "full"}])
def test_the_linearised_load_is_the_load_at_the_plans_velocity(terms):
    """With load_velocity, stage k's load is the predicted load carried from the estimate's
    velocity nu_hat to the stage's velocity nu_k by d tau_E / d nu: against the load model
    evaluated at nu_k itself. Exact (to rounding) for the relative Munk term, which is affine
    in nu; for the relative drag the error is second order in nu_k - nu_hat."""
    from components.waves import loads, physics
    from components.waves.field import WaveField
    waves = WaveField(sea_state="W2", wave_seed=3, n_components=48).waves
    ph = physics.Physics(**terms)
    pose, t = (50.0, 4.0, 0.08), 131.7
    nu_hat = np.array([0.25, -0.1, 0.04])
    tau_hat, jac = loads.wave_loads(waves, *pose, t, nu=nu_hat, physics=ph, jacobian=True)
    F_lin = shooting_step(OcpConfig(load_velocity=True))
    F_held = shooting_step(OcpConfig())
    mu = np.array([0.3, -0.2, 0.1])
    errors, held = [], []
    for scale in (0.05, 0.025):
        dnu = scale * np.array([0.5, 0.4, 0.3])
        x = np.concatenate([pose, nu_hat + dnu])
        exact = loads.wave_loads(waves, *pose, t, nu=nu_hat + dnu, physics=ph)
        want = F_held(x, mu, exact).full().ravel()
        errors.append(np.abs(F_lin(x, mu, tau_hat, jac.ravel(), nu_hat).full().ravel() - want).max())
        held.append(np.abs(F_held(x, mu, tau_hat).full().ravel() - want).max())
    if ph.drag == "absolute":
        assert max(errors) < 1e-12 < held[1]
    else:   # second order, and far closer than the load held at nu_hat
        assert errors[0] / errors[1] > 3.5 and errors[1] < 0.25 * held[1]
    # At the estimate's own velocity the load is the predicted one exactly.
    x = np.concatenate([pose, nu_hat])
    np.testing.assert_allclose(F_lin(x, mu, tau_hat, jac.ravel(), nu_hat).full().ravel(),
                               F_held(x, mu, tau_hat).full().ravel(), rtol=0, atol=1e-13)


def test_with_a_zero_load_jacobian_the_linearised_problem_is_the_held_one():
    """The paper's absolute physics: dtau_dnu = 0. The linearised problem solved with a zero
    Jacobian gives the held problem's solution (which the controller then solves instead, so
    the paper preset's results do not move); a Jacobian moves only a linearised controller."""
    config = OcpConfig()
    held, lin = nmpc_ocp.tracking_ocp(config), nmpc_ocp.tracking_ocp(OcpConfig(load_velocity=True))
    lay = Layout(config.N)
    x = X0 + np.array([0.2, -0.1, 0.03, 0.1, -0.05, 0.02])
    ref = np.tile(X0[:3], (config.N, 1))
    tau = np.tile(LOAD, (config.N, 1))
    w0 = lay.pack(np.repeat(x[None, :], config.N + 1, axis=0), np.zeros((config.N, 3)))
    guess = (w0, np.zeros(config.n_w), np.zeros(config.n_g))
    a = held.solve(x, ref, tau, np.zeros(3), *guess)
    b = lin.solve(x, ref, tau, np.zeros(3), *guess, np.zeros((config.N, 3, 3)))
    assert a.success and b.success
    np.testing.assert_allclose(b.w, a.w, rtol=0, atol=1e-9)

    rows = np.tile(LOAD, (51, 1))
    zero = dict(inputs(x_hat=x, tau_pred=rows), dtau_dnu=np.zeros(51 * 9))
    jac = np.zeros((51, 3, 3))
    jac[:, 2, 0], jac[:, 2, 1] = 6.0, -4.0          # a Munk-like dM/du, dM/dw
    given = dict(zero, dtau_dnu=jac.ravel())
    moved = NMPC(timing=False).output(0.0, given)["mu"]
    still = NMPC(timing=False, load_velocity="held").output(0.0, given)["mu"]
    np.testing.assert_array_equal(still, NMPC(timing=False, load_velocity="held").output(0.0, zero)["mu"])
    np.testing.assert_array_equal(NMPC(timing=False).output(0.0, zero)["mu"], still)
    assert np.abs(moved - still).max() > 1e-4


# -- preview, purity, restore ------------------------------------------------------------------

LOAD = np.array([30.0, -40.0, 2.0])


def test_invalid_or_unused_preview_is_a_zero_load():
    """preview_valid < 0.5, use_preview = False or no tau_pred at all: the solve is the one
    with a zero load, and preview_used says so; a valid preview changes the control."""
    rows = np.tile(LOAD, (51, 1))
    zero = NMPC(timing=False).output(0.0, inputs(tau_pred=np.zeros((51, 3))))
    absent = NMPC(timing=False).output(0.0, inputs())
    invalid = NMPC(timing=False).output(0.0, inputs(tau_pred=rows, valid=0.4))
    unused = NMPC(timing=False, use_preview=False).output(0.0, inputs(tau_pred=rows))
    used = NMPC(timing=False).output(0.0, inputs(tau_pred=rows, valid=0.5))
    for out in (absent, invalid, unused):
        np.testing.assert_array_equal(out["mu"], zero["mu"])
        assert out["preview_used"][0] == 0.0
    assert used["preview_used"][0] == 1.0 and zero["preview_used"][0] == 1.0
    # Against a known load the controller thrusts against it at once.
    assert used["mu"][0] < zero["mu"][0] - 0.1 and used["mu"][1] > zero["mu"][1] + 0.1


def test_output_is_side_effect_free_and_advance_commits_it():
    a, b = NMPC(timing=False), NMPC(timing=False)
    given = inputs(x_hat=X0 + [0.3, -0.2, 0.05, 0, 0, 0], tau_pred=np.tile(LOAD, (51, 1)))
    first = a.output(0.0, given)
    state = a.get_state()
    again = a.output(0.0, given)
    assert a.get_state() == state
    for name in first:
        np.testing.assert_array_equal(first[name], again[name])
    a.advance(0.0, 0.1, given)
    b.advance(0.0, 0.1, given)          # advance without a prior output: the same commit
    assert a.get_state() == b.get_state()
    assert a.get_state() != state
    np.testing.assert_array_equal(a.get_state()["mu_prev"], first["mu"])


def run_steps(c, k0, n, load=LOAD):
    outs = []
    for k in range(k0, k0 + n):
        t = 0.1 * k
        x = X0 + np.array([0.2 * np.cos(0.3 * k), -0.1 * np.sin(0.2 * k), 0.02 * np.sin(k), 0.1, 0.0, 0.0])
        given = inputs(x_hat=x, ref=horizon(51, slope=(0.01, -0.005, 0.0)),
                       tau_pred=np.tile(load * np.sin(0.1 * k), (51, 1)), valid=float(k % 7 != 3))
        outs.append(np.concatenate(list(c.output(t, given).values())))
        c.advance(t, 0.1, given)
    return np.array(outs)


@pytest.mark.parametrize("solver", ["ipopt", "sqpmethod", "rti"])
def test_state_restores_bit_identically_through_json(solver):
    c = NMPC(solver=solver, timing=False)
    run_steps(c, 0, 5)
    blob = json.dumps(c.get_state())
    first = run_steps(c, 5, 5)
    d = NMPC(solver=solver, timing=False)
    d.set_state(json.loads(blob))
    assert np.array_equal(run_steps(d, 5, 5), first)


def test_solve_time_is_reported_and_does_not_feed_back():
    timed, untimed = NMPC(), NMPC(timing=False)
    a, b = run_steps(timed, 0, 4), run_steps(untimed, 0, 4)
    col = 3 + 3 + 1                                     # mu, eta_end, preview_used, stats...
    assert np.all(a[:, col] > 0.0) and np.all(b[:, col] == 0.0)
    a[:, col] = 0.0
    assert np.array_equal(a, b)


# -- fallbacks -------------------------------------------------------------------------------

def test_failed_solve_applies_the_shifted_plan_then_the_cpd():
    """Solves forced to fail (an iteration cap of zero) after a good one: mu is the good
    plan's next control, step by step, for N - 1 steps; then the C-PD, stepped all along,
    takes over; every failed step is counted."""
    N = 5
    good = NMPC(N=N, timing=False)
    given = inputs(x_hat=X0 + [0.3, -0.2, 0.0, 0, 0, 0])
    good.output(0.0, given)
    good.advance(0.0, 0.1, given)
    _, U = good.last_plan()
    failing = NMPC(N=N, max_iter=0, timing=False)
    failing.set_state(good.get_state())
    cpd = CascadedPD(**PREVIOUS_GAINS)      # the NMPC's fallback gains
    cpd.set_state(good.get_state()["cpd"])
    for k in range(1, N + 3):
        out = failing.output(0.1 * k, given)
        assert out["stats"][2] == nmpc_ocp.ITERATION_LIMIT
        assert out["stats"][4] == k                                # fallbacks so far
        if k < N:
            assert out["stats"][3] == 1
            np.testing.assert_array_equal(out["mu"], np.clip(U[k], -1, 1))
        else:
            assert out["stats"][3] == 2
            np.testing.assert_array_equal(out["mu"], cpd.output(0.1 * k, {"x_hat": given["x_hat"],
                                                                           "x_ref": X0[:3]})["mu"])
        failing.advance(0.1 * k, 0.1, given)
        cpd.advance(0.1 * k, 0.1, {"x_hat": given["x_hat"], "x_ref": X0[:3]})
    assert failing.fallbacks == N + 2


def test_unreachable_hard_terminal_set_is_a_counted_fallback():
    """A hard terminal disc of 1 cm about a reference 3 m away cannot be reached in 2 s at
    the vehicle's top speed (< 1 m/s): the solver reports failure, the C-PD acts; the soft
    set of the same radius is solved."""
    given = inputs(ref=horizon(51, start=X0[:3] + [3.0, 0.0, 0.0]))
    hard = NMPC(terminal="hard", terminal_radius=0.01, timing=False)
    out = hard.output(0.0, given)
    assert out["stats"][2] in (nmpc_ocp.INFEASIBLE, nmpc_ocp.FAILED, nmpc_ocp.ITERATION_LIMIT)
    assert out["stats"][3] == 2 and out["stats"][4] == 1
    assert np.all(np.abs(out["mu"]) <= 1.0)
    soft = NMPC(terminal="soft", terminal_radius=0.01, timing=False).output(0.0, given)
    assert soft["stats"][2] == nmpc_ocp.SOLVED and soft["stats"][3] == 0


def test_time_limit_counts_overruns_and_acts_only_when_asked():
    given = inputs()
    count = NMPC(time_limit=1e-9)
    out = count.output(0.0, given)
    assert out["stats"][5] == 1 and out["stats"][3] == 0 and out["stats"][2] == nmpc_ocp.SOLVED
    act = NMPC(time_limit=1e-9, time_limit_action="fallback")
    out = act.output(0.0, given)
    assert out["stats"][2] == nmpc_ocp.TIME_LIMIT and out["stats"][3] == 2 and out["stats"][4] == 1


# -- bad input -------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, match", [
    ({"N": 0}, "N"), ({"N": 2.5}, "N"), ({"N": 60, "max_horizon": 50}, "N"),
    ({"dt": 0.0}, "dt"), ({"Q": (250.0, -1.0, 250.0)}, "Q"), ({"P": (1.0, 2.0)}, "P"),
    ({"R": (1.0, float("nan"), 1.0)}, "R"), ({"R_delta": (1.0, 1.0, -1.0)}, "R_delta"),
    ({"terminal": "ball"}, "terminal"), ({"terminal_radius": 0.0}, "terminal_radius"),
    ({"terminal_weight": -1.0}, "terminal_weight"), ({"solver": "snopt"}, "solver"),
    ({"solver": "sqpmethod", "qp_solver": "cplex"}, "qp_solver"), ({"hessian": "bfgs"}, "hessian"),
    ({"max_iter": -1}, "max_iter"), ({"tol": 0.0}, "tol"), ({"n_substeps": 0}, "n_substeps"),
    ({"use_preview": "yes"}, "use_preview"), ({"time_limit": -1.0}, "time_limit"),
    ({"time_limit_action": "panic"}, "time_limit_action"), ({"params": "BlueROV2"}, "params"),
    ({"load_velocity": "frozen"}, "load_velocity"),
])
def test_bad_parameters_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NMPC(**kwargs)


@pytest.mark.parametrize("change, match", [
    ({"x_hat": X0[:5]}, "x_hat"), ({"x_hat": X0 * np.nan}, "x_hat"),
    ({"x_ref_horizon": horizon(20)}, "x_ref_horizon"), ({"x_ref_horizon": np.zeros(64)}, "x_ref_horizon"),
    ({"tau_pred": np.zeros(30)}, "tau_pred"), ({"tau_pred": np.full(153, np.inf)}, "tau_pred"),
    ({"preview_valid": np.array([1.0, 0.0])}, "preview_valid"),
    ({"dtau_dnu": np.zeros(9 * 51 - 3)}, "dtau_dnu must hold rows of 9 values"),
    ({"dtau_dnu": np.zeros(9 * 10)}, "at least 20 rows"), ({"dtau_dnu": np.full(9 * 51, np.nan)}, "dtau_dnu"),
])
def test_bad_inputs_are_named(change, match):
    given = {**inputs(tau_pred=np.zeros((51, 3))), **change}
    with pytest.raises(ValueError, match=match):
        NMPC().output(0.0, given)
    missing = inputs()
    del missing["x_ref_horizon"]
    with pytest.raises(ValueError, match="x_ref_horizon"):
        NMPC().output(0.0, missing)


def test_bad_state_and_step_are_named():
    c = NMPC()
    state = c.get_state()
    with pytest.raises(ValueError, match="keys"):
        c.set_state({"w": None})
    with pytest.raises(ValueError, match="state.mu_prev"):
        c.set_state({**state, "mu_prev": [0.0, 1.0]})
    with pytest.raises(ValueError, match="state.lam_g"):
        c.set_state({**state, "lam_g": [float("nan")] * len(state["lam_g"])})
    with pytest.raises(ValueError, match="h"):
        c.advance(0.0, 0.2, inputs())


def test_layout_shift_drops_the_first_stage_and_keeps_the_slack():
    lay = Layout(3)
    X = np.arange(24.0).reshape(4, 6)
    U = -np.arange(9.0).reshape(3, 3)
    w = lay.pack(X, U, 7.0)
    shifted = lay.shift(w)
    np.testing.assert_array_equal(lay.states(shifted), np.vstack([X[1:], X[-1:]]))
    np.testing.assert_array_equal(lay.controls(shifted), np.vstack([U[1:], U[-1:]]))
    assert shifted[lay.s] == 7.0
    # The mapping is the decision vector's interleaving: x_0, mu_0, x_1, ...
    np.testing.assert_array_equal(w[:9], np.concatenate([X[0], U[0]]))
    # Two stages later, and past the horizon's end; with the state set's slacks.
    soft = Layout(3, 6)
    S = 100.0 + np.arange(6.0).reshape(3, 2)
    w = soft.pack(X, U, 7.0, S)
    for steps, rows in ((2, [2, 3, 3, 3]), (5, [3, 3, 3, 3])):
        shifted = soft.shift(w, steps)
        np.testing.assert_array_equal(soft.states(shifted), X[rows])
        np.testing.assert_array_equal(soft.controls(shifted), U[np.minimum(rows[:3], 2)])
        np.testing.assert_array_equal(shifted[soft.sigma], S[np.minimum(rows[:3], 2)])
        assert shifted[soft.s] == 7.0


@pytest.mark.parametrize("name", ["W1", "W2", "W3", "wind", "swell"])
def test_the_robust_scenarios_carry_the_robust_configuration(name):
    """``scenarios/nmpc_robust_*.toml`` say ``nmpc.ROBUST``: every value, each only once, the
    rest (R, R_delta) the defaults ROBUST gives too."""
    import tomllib
    from pathlib import Path

    from components.control import nmpc
    path = Path(__file__).resolve().parents[2] / "scenarios" / f"nmpc_robust_{name}.toml"
    given = tomllib.loads(path.read_text())["fmus"]["controller"]["parameters"]
    r = nmpc.ROBUST
    expected = {"solver": r["solver"], "pitch_max": r["pitch_max"], "pitch_rate_max": r["pitch_rate_max"],
                "soft_weight": r["soft_weight"], "line_search": r["line_search"],
                **{f"{m}.{dof}": r[m][i] for m in ("Q", "P") for i, dof in enumerate(("x", "depth", "theta"))}}
    assert given == expected
    assert tuple(r["R"]) == tuple(r["R_delta"]) == nmpc.PAPER_WEIGHTS["R"] == nmpc.PAPER_WEIGHTS["R_delta"]
    assert set(r) == {"solver", "Q", "P", "R", "R_delta", "pitch_max", "pitch_rate_max", "soft_weight",
                      "line_search"}
