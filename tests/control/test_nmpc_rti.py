"""The RTI and SQP solvers of the NMPC (components/control/nmpc_rti.py): the condensed QP
against the nonlinear cost and model it stands for, the compiled condensing against its numpy
twin, the converged SQP against IPOPT on the same problems (with the soft state set and the
load's velocity Jacobian too), the preparation/feedback split against preparing on the new
inputs, DAQP's workspace history, state restore, a failed QP's fallback, and the RTI's line
search against the merit function it stands for."""
import dataclasses
import json

import numpy as np
import pytest

from components.control import nmpc_ocp, nmpc_rti
from components.control.nmpc import NMPC
from components.control.nmpc_ocp import OcpConfig, TrackingOcp, shooting_step

X0 = np.array([50.0, 8.0, 0.0, 0.0, 0.0, 0.0])
N = 20


def problem(seed=0, pitch=0.05):
    """A problem like the NMPC's in waves: an estimate off the reference, a moving reference,
    a wave-like load preview and a previous control."""
    rng = np.random.default_rng(seed)
    x_hat = X0 + np.array([0.2, -0.15, pitch, 0.1, -0.05, 0.02])
    k = np.arange(1, N + 1)
    ref = np.column_stack([50.0 + 0.02 * k, 8.0 - 0.01 * k, np.zeros(N)])
    t = 0.1 * np.arange(N)
    tau = np.column_stack([25 * np.sin(0.9 * t + rng.uniform(0, 6)), -30 * np.cos(0.9 * t),
                           2.0 * np.sin(0.9 * t + 1.0)])
    return x_hat, ref, tau, np.array([0.1, -0.2, 0.05])


def rti_config(**kw):
    return OcpConfig(**{"solver": "sqp", "hessian": "gauss-newton", "max_iter": 50, "tol": 1e-10,
                        "tol_du": 1e-10, **kw})


def test_the_condensed_qp_is_the_cost_over_the_linearised_model():
    """Independent evaluation: the QP's 1/2 z'Hz + g'z (less the slack's regularisation)
    equals the NLP cost J of the plan w_bar + dw(z) minus its value at z = 0, with dw from
    the condensed prediction, and that prediction agrees with the nonlinear shooting step to
    second order in du."""
    c = rti_config()
    eng = nmpc_rti.RtiOcp(c)
    x_hat, ref, tau, mu_prev = problem()
    rng = np.random.default_rng(1)
    w = eng.rollout(x_hat + [0.01, 0, 0, 0, 0, 0], tau, None)     # off x_hat: the embedding
    w[eng.layout.u] = rng.uniform(-0.3, 0.3, (N, 3))
    w[eng.layout.s] = 0.2
    prep = eng.prepare(w, ref, tau, mu_prev)
    g, _, aff = eng.qp_data(prep, x_hat, ref, tau, mu_prev)
    R, Rd = np.array(c.R), np.array(c.R_delta)

    def cost(w):
        X, U = eng.layout.states(w), eng.layout.controls(w)
        e = X[1:, :3] - ref
        dU = U - np.vstack([mu_prev, U[:-1]])
        return (np.sum(np.vstack([np.tile(c.Q, (N - 1, 1)), c.P]) * e ** 2) + np.sum(R * U ** 2)
                + np.sum(Rd * dU ** 2) + c.terminal_weight * w[eng.layout.s])
    J0 = cost(eng.expand(prep, np.zeros(eng.nz), aff))
    H = prep.H.copy()
    H[eng.i_s, eng.i_s] = 0.0
    F = shooting_step(c)
    for scale in (1e-2, 1e-1):
        z = np.zeros(eng.nz)
        z[:eng.n_u] = rng.normal(0.0, scale, eng.n_u)
        z[eng.i_s] = 0.05
        w_z = eng.expand(prep, z, aff)
        assert cost(w_z) - J0 == pytest.approx(g @ z + 0.5 * z @ H @ z, rel=1e-10)
    # The prediction about a consistent plan (no gaps, x_bar_0 = x_hat) against the model:
    # its error shrinks as du^2.
    U0 = rng.uniform(-0.3, 0.3, (N, 3))

    def simulate(U):
        X = [x_hat]
        for k in range(N):
            X.append(np.asarray(F(X[-1], U[k], tau[k])).ravel())
        return np.array(X)
    w = eng.layout.pack(simulate(U0), U0)
    prep = eng.prepare(w, ref, tau, mu_prev)
    _, _, aff = eng.qp_data(prep, x_hat, ref, tau, mu_prev)
    errors = []
    for scale in (1e-3, 2e-3):
        z = np.zeros(eng.nz)
        z[:eng.n_u] = scale * np.sin(np.arange(eng.n_u))
        w_z = eng.expand(prep, z, aff)
        errors.append(np.abs(simulate(eng.layout.controls(w_z)) - eng.layout.states(w_z)).max())
    assert errors[0] < 1e-5 and errors[1] / errors[0] == pytest.approx(4.0, rel=0.1)


def compiled_and_numpy(c):
    """The engine of c on the compiled path (``rti_kernel``) and on the numpy path."""
    fast, slow = nmpc_rti.RtiOcp(c), nmpc_rti.RtiOcp(c, compiled_step=False)
    if fast.kernel is None:
        pytest.skip(f"no compiled step on this machine: {fast.codegen_error}")
    assert slow.kernel is None
    return fast, slow


@pytest.mark.parametrize("variant", ["paper", "state set", "load jacobian", "hard terminal"])
def test_the_compiled_step_is_the_numpy_path_to_rounding(variant):
    """A second implementation: the compiled preparation (G, H, the rows, gradient and
    bounds), feedback (gradient, bounds, predicted states), working set and expansion against
    the numpy path's, at a point off the problem (gaps, an estimate off x_bar_0, slacks) and
    inputs off the prepared ones."""
    kw, jac = {}, None
    if variant == "state set":
        kw = {"pitch_max": 0.05, "pitch_rate_max": 0.3, "soft_weight": 100.0}
    elif variant == "load jacobian":
        kw, jac = {"load_velocity": True}, np.tile([0, 0, 3.0, 0, 0, 0, 6.0, -4.0, 0], (N, 1))
    elif variant == "hard terminal":
        kw = {"terminal": "hard", "terminal_radius": 0.3}
    fast, slow = compiled_and_numpy(rti_config(**kw))
    x_hat, ref, tau, mu_prev = problem(pitch=0.15)
    rng = np.random.default_rng(1)
    lay = slow.layout
    w = slow.rollout(x_hat + [0.01, 0, 0, 0, 0, 0], tau, None)
    w[lay.u] = rng.uniform(-0.3, 0.3, (N, 3))
    w[lay.x[1:]] += rng.normal(0.0, 1e-3, (N, 6))          # shooting gaps
    w[lay.s] = 0.2
    w[lay.sigma] = rng.uniform(0.0, 0.1, lay.sigma.shape)
    nu_hat = x_hat[3:] + 0.01
    preps = [e.prepare(w, ref, tau, mu_prev, jac, nu_hat, 3.0) for e in (fast, slow)]
    for name in ("loads", "G", "H", "A", "g_const", "a_f", "lb", "ub"):
        a, b = (getattr(p, name) for p in preps)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-14 * np.abs(b).max(), err_msg=name)
    x1, ref1, tau1, mu1 = x_hat + 0.003, ref + 0.01, 1.1 * tau, mu_prev + 0.05
    loads = slow.stage_loads(w, tau1, jac, x1[3:])
    data = [e.qp_vectors(p, x1, ref1, loads, mu1) for e, p in zip((fast, slow), preps)]
    for name, a, b in zip(("g", "bupper", "blower", "aff"), *data):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-14 * np.abs(b).max(), err_msg=name)
    z = rng.normal(0.0, 0.1, slow.nz)
    lam = rng.normal(0.0, 1.0, slow.nz + slow.n_rows) * (rng.uniform(size=slow.nz + slow.n_rows) < 0.5)
    new = [e.expand_with_multipliers(p, z, lam, d[3]) for e, p, d in zip((fast, slow), preps, data)]
    np.testing.assert_allclose(new[0][0], new[1][0], rtol=0, atol=1e-14 * np.abs(new[1][0]).max())
    for a, b in zip(new[0][1:], new[1][1:]):
        assert np.array_equal(a, b)
    assert np.array_equal(fast.active_set(*new[0][1:]), slow.active_set(*new[1][1:]))


@pytest.mark.parametrize("solver", ["rti", "sqp"])
def test_the_compiled_step_gives_the_numpy_paths_controls_on_recorded_problems(solver):
    """The W1 loop's recorded inputs (``nmpc_loop.w1_top_leg``, paper weights) replayed to
    an NMPC on each path: the same controls at every step, to rounding."""
    from components.control import nmpc_loop
    recorder = NMPC(solver="rti", timing=False)
    inputs = []
    output = recorder.output

    def recording(t, given):
        inputs.append((t, {k: np.array(v, copy=True) for k, v in given.items()}))
        return output(t, given)
    recorder.output = recording
    nmpc_loop.w1_top_leg(recorder, 25)
    controllers = [NMPC(solver=solver, timing=False) for _ in range(2)]
    fast, slow = compiled_and_numpy(controllers[0].config)
    controllers[0].ocp, controllers[1].ocp = nmpc_rti.RtiSolver(fast), nmpc_rti.RtiSolver(slow)
    mu = [[], []]
    for t, given in inputs[:-1]:
        for c, m in zip(controllers, mu):
            out = c.output(t, given)
            assert out["stats"][2] == nmpc_ocp.SOLVED
            m.append(out["mu"])
            c.advance(t, 0.1, given)
    assert np.abs(np.array(mu[0]) - np.array(mu[1])).max() < 1e-9


def ipopt_first_control(config, x_hat, ref, tau, mu_prev, jac=None):
    ip = TrackingOcp(config)
    w0 = ip.layout.pack(np.repeat(x_hat[None], N + 1, 0), np.zeros((N, 3)))
    sol = ip.solve(x_hat, ref, tau, mu_prev, w0, np.zeros(config.n_w), np.zeros(config.n_g), jac)
    assert sol.success
    return sol


@pytest.mark.parametrize("variant", ["paper", "state set", "load jacobian", "hard terminal"])
def test_the_converged_sqp_is_ipopts_solution(variant):
    """The same NLP solved by IPOPT (tight tolerance) and by the SQP with the QP engine:
    the same plan; with the soft state set binding (a pitch bound below the unconstrained
    plan's pitch), the load's velocity Jacobian and the hard terminal disc."""
    x_hat, ref, tau, mu_prev = problem(pitch=0.15)
    kw, jac = {}, None
    if variant == "state set":
        kw = {"pitch_max": 0.05, "pitch_rate_max": 0.3, "soft_weight": 100.0}
    elif variant == "load jacobian":
        kw = {"load_velocity": True}
        jac = np.tile([0, 0, 3.0, 0, 0, 0, 6.0, -4.0, 0], (N, 1))
    elif variant == "hard terminal":
        kw = {"terminal": "hard", "terminal_radius": 0.3}
    solver = nmpc_rti.RtiSolver(nmpc_rti.RtiOcp(rti_config(**kw)))
    c = solver.config
    sol = solver.solve(x_hat, ref, tau, mu_prev, None, np.zeros(c.n_w), np.zeros(c.n_g), jac)
    assert sol.status == nmpc_ocp.SOLVED
    # IPOPT in CasADi's virtual machine: no library to compile for the variants.
    ref_sol = ipopt_first_control(OcpConfig(tol=1e-12, max_iter=500, codegen=False, **kw), x_hat, ref, tau,
                                  mu_prev, jac)
    lay = solver.layout
    u, u_ip = lay.controls(sol.w), lay.controls(ref_sol.w)
    np.testing.assert_allclose(u, u_ip, atol=1e-6 * np.abs(u_ip).max())
    np.testing.assert_allclose(lay.states(sol.w), lay.states(ref_sol.w), atol=1e-6)
    if variant == "state set":
        theta = lay.states(sol.w)[1:, 2]
        assert np.abs(theta).max() > 0.05 + 1e-3                  # soft: the bound is not hard
        sigma = sol.w[lay.sigma]
        np.testing.assert_allclose(sigma[:, 0], np.maximum(np.abs(theta) - 0.05, 0.0), atol=1e-7)


def test_a_state_set_that_never_binds_changes_nothing():
    """Exact penalty: bounds beyond the plan's pitch and pitch rate give the plan without them."""
    x_hat, ref, tau, mu_prev = problem()
    plans = []
    for kw in ({}, {"pitch_max": 1.5, "pitch_rate_max": 5.0}):
        s = nmpc_rti.RtiSolver(nmpc_rti.RtiOcp(rti_config(**kw)))
        sol = s.solve(x_hat, ref, tau, mu_prev, None, np.zeros(s.config.n_w), np.zeros(s.config.n_g))
        plans.append(s.layout.controls(sol.w))
        if kw:
            assert np.all(sol.w[s.layout.sigma] == 0.0)
    np.testing.assert_allclose(plans[1], plans[0], atol=1e-9)


def steps(c, k0, n, seed=3):
    """n closed-loop-like steps of an NMPC: estimates near the moving reference, a preview
    that changes from step to step (so the prediction of the preparation is never exact)."""
    outs = []
    for k in range(k0, k0 + n):
        t = 0.1 * k
        x = X0 + np.array([0.1 * np.cos(0.3 * k), -0.05 * np.sin(0.2 * k), 0.02 * np.sin(k), 0.05, 0.0, 0.0])
        rows = np.arange(51)
        given = {"x_hat": x,
                 "x_ref_horizon": np.column_stack([50 + 0.01 * (k + rows), 8.0 + 0 * rows, 0 * rows]).ravel(),
                 "tau_pred": np.column_stack([20 * np.sin(0.6 * (t + 0.1 * rows)) + 0.3 * np.sin(7 * k),
                                              -15 * np.cos(0.6 * (t + 0.1 * rows)), 0.5 + 0 * rows]).ravel(),
                 "preview_valid": np.array([1.0])}
        outs.append(np.concatenate(list(c.output(t, given).values())))
        c.advance(t, 0.1, given)
    return np.array(outs)


def test_state_restores_bit_identically_with_the_prepared_qp():
    """The state carries the linearisation point, the multipliers (the active set) and the
    predicted parameters the next QP was prepared with; a fresh controller (a fresh DAQP
    workspace) restored from it continues bit for bit."""
    c = NMPC(solver="rti", pitch_max=0.1, pitch_rate_max=0.5, timing=False)
    steps(c, 0, 6)
    blob = json.dumps(c.get_state())
    assert json.loads(blob)["rti"] is not None
    first = steps(c, 6, 6)
    d = NMPC(solver="rti", pitch_max=0.1, pitch_rate_max=0.5, timing=False)
    steps(d, 0, 3, seed=9)              # another history in its own workspace
    d.set_state(json.loads(blob))
    assert np.array_equal(steps(d, 6, 6), first)


def test_the_split_is_first_order_in_the_prediction_error():
    """The feedback on a QP prepared with the predicted preview, against the QP prepared on
    the new inputs: equal when the prediction is exact; otherwise apart by the Jacobians'
    change with the load times the step, linear in the prediction error and small."""
    x_hat, ref, tau, mu_prev = problem()
    s = nmpc_rti.RtiSolver(nmpc_rti.RtiOcp(rti_config(solver="rti", max_iter=1)))
    c = s.config
    first = s.solve(x_hat, ref, tau, mu_prev, None, np.zeros(c.n_w), np.zeros(c.n_g))
    w0 = s.layout.shift(first.w)
    lam_x, lam_g = s.layout.shift(first.lam_x), first.lam_g
    x1 = s.layout.states(w0)[0] + [0.002, -0.001, 0.001, 0.0, 0.01, 0.0]
    diffs = []
    for error in (0.0, 1.0, 2.0):
        predicted = tau + error * np.array([1.0, -1.0, 0.1])
        s.prepare(w0, ref, predicted, mu_prev, lam_f=0.0)
        fed = s.solve(x1, ref, tau, mu_prev, w0, lam_x, lam_g)
        s.discard_preparation()
        fresh = s.solve(x1, ref, tau, mu_prev, w0, lam_x, lam_g)
        assert fed.status == fresh.status == nmpc_ocp.SOLVED
        diffs.append(np.abs(s.layout.controls(fed.w)[0] - s.layout.controls(fresh.w)[0]).max())
    assert diffs[0] == 0.0
    assert 0.0 < diffs[1] < 1e-3 and diffs[2] / diffs[1] == pytest.approx(2.0, rel=0.25)


@pytest.mark.parametrize("load", ["affine", "bilinear"])
def test_the_feedback_is_the_rti_step_on_a_velocity_dependent_preview(load):
    """The consistent physics' preview (``components.dswp``): the loads tau_pred at the
    estimate's velocity nu_hat and their Jacobian dtau_dnu there, with the estimate's
    velocity swinging from step to step. The RTI's controls against the RTI prepared on the
    new inputs (an independent path: ``solve`` linearising at the warm start itself).
    "affine": a load tau0_k + J (nu - nu_0), so the stage loads tau_pred[k] + J (nu_k -
    nu_hat) do not depend on the estimate: the preparation's prediction (this step's tables
    one row later, relative to this step's nu_hat) is exact and the feedback on it equal to
    rounding. "bilinear": a Munk-like moment k (u - u_p)(w - w_p), whose Jacobian moves with
    the estimate: a preparation made with the last step's Jacobian is redone, equal again."""
    nu_0 = np.array([0.1, 0.0, 0.0])
    split, fresh = (NMPC(solver="rti", timing=False) for _ in range(2))
    rows = np.arange(51)
    diffs = []
    for k in range(10):
        t = 0.1 * k
        x = X0 + np.array([0.05 * np.cos(0.3 * k), -0.03, 0.04 * (-1) ** k, 0.2 * (-1) ** k, 0.1, 0.6 * (-1) ** k])
        phase = 0.06 * (k + rows)
        tau0 = np.column_stack([20 * np.sin(phase), -15 * np.cos(phase), 2.0 * np.sin(phase)])
        if load == "affine":
            J = np.array([[-8.0, 0.0, 0.5], [0.0, -12.0, 0.0], [0.4, -3.0, -0.3]])
            tau, jac = tau0 + J @ (x[3:] - nu_0), np.tile(J.ravel(), 51)
        else:
            u_rel, w_rel = x[3] - 0.3 * np.cos(phase), x[4] - 0.3 * np.sin(phase)
            tau = tau0 + np.column_stack([0 * rows, 0 * rows, 9.0 * u_rel * w_rel])
            jac = np.column_stack([np.zeros((51, 6)), 9.0 * w_rel, 9.0 * u_rel, 0 * rows]).ravel()
        given = {"x_hat": x,
                 "x_ref_horizon": np.column_stack([50 + 0.01 * (k + rows), 8.0 + 0 * rows, 0 * rows]).ravel(),
                 "tau_pred": tau.ravel(), "dtau_dnu": jac, "preview_valid": np.array([1.0])}
        fresh.ocp.discard_preparation()         # solve() prepares on the inputs it is given
        a, b = split.output(t, given), fresh.output(t, given)
        assert a["stats"][2] == b["stats"][2] == nmpc_ocp.SOLVED
        diffs.append(np.abs(a["mu"] - b["mu"]).max())
        for c in (split, fresh):
            c.advance(t, 0.1, given)
    assert max(diffs) < 1e-9


@pytest.mark.slow
def test_rti_follows_ipopt_in_a_closed_loop():
    """The RTI's controls against IPOPT's in the same closed loop (the square mission's first
    leg against a constant load, known in advance): within 1e-3 of the thrust range at every
    step, the same tracking to 0.1 mm."""
    from components.control import nmpc_loop as loop
    from components.reference.square import SquareMission
    mission = SquareMission(mission_start=0.0, mission_duration=40.0, horizon=50)
    load = [15.0, -20.0, 1.0]
    runs = [loop.run(NMPC(solver=solver, timing=False), mission, 60, disturbance=loop.constant(load),
                     preview=loop.constant_preview(load, 51)) for solver in ("rti", "ipopt")]
    assert np.abs(runs[0].mu - runs[1].mu).max() < 1e-3
    np.testing.assert_allclose(runs[0].rmse(), runs[1].rmse(), atol=1e-4)


def test_a_failed_qp_falls_back_and_is_counted(monkeypatch):
    """DAQP reporting infeasibility (from the warm start and again cold): the status says so,
    the shifted plan is applied and the fallback counted; the next QP that solves takes over."""
    c = NMPC(solver="rti", timing=False)
    steps(c, 0, 3)
    real = nmpc_rti.RtiSolver._step

    def failing(self, *args):
        real(self, *args)
        return nmpc_rti.Step(nmpc_rti._DAQP_STATUS[-1])
    monkeypatch.setattr(nmpc_rti.RtiSolver, "_step", failing)
    out = steps(c, 3, 2)
    assert list(out[:, 9]) == [nmpc_ocp.INFEASIBLE] * 2           # stats.status
    assert list(out[:, 10]) == [1, 1] and list(out[:, 11]) == [1, 2]  # fallback, fallbacks
    monkeypatch.setattr(nmpc_rti.RtiSolver, "_step", real)
    out = steps(c, 5, 1)
    assert out[0, 9] == nmpc_ocp.SOLVED and out[0, 10] == 0 and out[0, 11] == 2


def test_daqp_workspace_history_does_not_change_a_solve():
    """The fixed update order (H and A, then the gradient, bounds and working set): a
    workspace that solved other QPs before gives the same bits as a fresh one."""
    x_hat, ref, tau, mu_prev = problem()
    eng = nmpc_rti.RtiOcp(rti_config())
    a, b = nmpc_rti.RtiSolver(eng), nmpc_rti.RtiSolver(eng)
    c = eng.config
    for seed in (4, 5):                                      # another history for a
        xo, ro, to, mo = problem(seed)
        a.solve(xo, ro, to, mo, None, np.zeros(c.n_w), np.zeros(c.n_g))
    sa = a.solve(x_hat, ref, tau, mu_prev, None, np.zeros(c.n_w), np.zeros(c.n_g))
    sb = b.solve(x_hat, ref, tau, mu_prev, None, np.zeros(c.n_w), np.zeros(c.n_g))
    assert np.array_equal(sa.w, sb.w) and np.array_equal(sa.lam_x, sb.lam_x)


ROBUST_LIKE = {"load_velocity": True, "pitch_max": 0.17, "pitch_rate_max": 0.5, "soft_weight": 1.0e4,
               "Q": (400.0, 400.0, 3282.8), "P": (400.0, 400.0, 3282.8)}


@pytest.mark.parametrize("codegen", [True, False])
def test_the_line_searchs_merit_is_the_sqps_merit(codegen):
    """Second implementation: the compiled merit (stage loads, shooting steps and the sums in
    one CasADi function) equals ``RtiOcp.merit`` on the numpy path's stage loads and
    shooting steps, with and without the load Jacobian and the state set, to rounding."""
    rng = np.random.default_rng(7)
    weights = {"P": (100.0, 200.0, 50.0), "R": (1.0, 2.0, 3.0), "R_delta": (4.0, 5.0, 6.0)}   # Q != P, R != R_delta
    for kw in ({**ROBUST_LIKE, **weights, "pitch_rate_max": 0.2}, {"load_velocity": True, **weights}):
        eng = nmpc_rti.RtiOcp(OcpConfig(solver="rti", hessian="gauss-newton", line_search=True,
                                        codegen=codegen, **kw))
        c, lay = eng.config, eng.layout
        penalty = nmpc_rti.line_search_penalty(c)
        assert penalty == (2.0e4 if c.n_soft else nmpc_rti.MERIT_PENALTY)
        x_hat, ref, tau, mu_prev = problem(3)
        for jac in (None, rng.normal(0.0, 5.0, (N, 9))):
            w = eng.rollout(x_hat, tau, None) + rng.normal(0.0, 0.05, c.n_w)   # gaps, violations
            w[lay.s] = 0.1
            if c.n_soft:
                w[lay.sigma] = np.abs(w[lay.sigma])
                X, sigma = lay.states(w)[1:], w[lay.sigma]
                for row, limit, i in ((2, c.pitch_max, 0), (5, c.pitch_rate_max, 1)):   # both rows violated
                    assert np.max(np.abs(X[:, row]) - limit - sigma[:, i]) > 0.0
            x_next = eng.linearise(w, eng.stage_loads(w, tau, jac, x_hat[3:]))[0]
            expected = eng.merit(w, x_next, x_hat, ref, mu_prev, penalty)
            assert eng.merit_at(w, x_hat, ref, mu_prev, tau, jac) == pytest.approx(expected, rel=1e-12)


def step_from_afar(seed):
    """An RTI step linearised at a rollout from another state than the estimate, with a
    random load Jacobian of the size the consistent physics gives in a large sea: (engine,
    solver, prepared QP, step, inputs)."""
    rng = np.random.default_rng(seed)
    eng = nmpc_rti.RtiOcp(OcpConfig(solver="rti", hessian="gauss-newton", line_search=True, **ROBUST_LIKE))
    x_hat, ref, tau, mu_prev = problem()
    jac = np.tile(rng.normal(size=9) * rng.choice([3.0, 10.0, 30.0, 100.0]), (N, 1))
    w0 = eng.rollout(x_hat + rng.normal(size=6) * rng.choice([0.05, 0.2, 0.5]), tau, None)
    solver = nmpc_rti.RtiSolver(eng)
    prep = eng.prepare(w0, ref, tau, mu_prev, jac, x_hat[3:])
    step = solver._step(prep, x_hat, ref, tau, mu_prev, jac, np.zeros(eng.config.n_w), np.zeros(eng.config.n_g))
    return eng, solver, prep, step, (x_hat, ref, mu_prev, tau, jac)


def test_the_line_search_takes_a_full_step_that_decreases_the_merit_unchanged():
    """Where the full step lowers the merit, the solve with the line search is the plain
    RTI's bit for bit: the iterate and both multipliers."""
    eng, solver, prep, step, (x_hat, ref, mu_prev, tau, jac) = step_from_afar(1)
    assert step.status == nmpc_ocp.SOLVED
    assert (eng.merit_at(step.w, x_hat, ref, mu_prev, tau, jac)
            < eng.merit_at(prep.w_bar, x_hat, ref, mu_prev, tau, jac))
    c = eng.config
    plain = nmpc_rti.RtiOcp(dataclasses.replace(c, line_search=False))
    with_ls, without = (nmpc_rti.RtiSolver(e).solve(x_hat, ref, tau, mu_prev, prep.w_bar, np.zeros(c.n_w),
                                                    np.zeros(c.n_g), dtau_dnu=jac) for e in (eng, plain))
    assert with_ls.status == without.status == nmpc_ocp.SOLVED
    for a, b in ((with_ls.w, without.w), (with_ls.lam_x, without.lam_x), (with_ls.lam_g, without.lam_g)):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("seed", [37, 82, 197])
def test_the_line_search_halves_a_step_that_raises_the_merit(seed):
    """Steps whose full length raises the merit (states planned far beyond any the model
    reaches): the iterate taken is on the step's line at a power of one half, and lowers
    the merit; the planned pitch rates come back to the model's range."""
    eng, solver, prep, step, (x_hat, ref, mu_prev, tau, jac) = step_from_afar(seed)
    phi0 = eng.merit_at(prep.w_bar, x_hat, ref, mu_prev, tau, jac)
    assert step.status == nmpc_ocp.SOLVED and eng.merit_at(step.w, x_hat, ref, mu_prev, tau, jac) > phi0
    w = solver._shortened(prep, step, x_hat, ref, tau, mu_prev, jac)
    assert eng.merit_at(w, x_hat, ref, mu_prev, tau, jac) < phi0
    lay = eng.layout
    free = np.concatenate([lay.x.ravel(), lay.u.ravel()])      # the slacks are clipped at 0
    t = (w - prep.w_bar)[free] / (step.w - prep.w_bar)[free]
    t = t[np.isfinite(t)]
    assert np.allclose(t, t[0], rtol=1e-9) and np.log2(t[0]) == pytest.approx(round(np.log2(t[0])), abs=1e-9)
    assert 0.0 < t[0] < 1.0
    q_full, q = (np.abs(lay.states(v)[:, 5]).max() for v in (step.w, w))
    assert q < q_full


def test_a_step_no_length_of_which_decreases_the_merit_is_a_failed_solve():
    """A full step planning pitch rates of 1e5 rad/s, still absurd at 1/128 of its length:
    the solve fails (the NMPC falls back) and keeps its linearisation point."""
    eng, solver, prep, step, (x_hat, ref, mu_prev, tau, jac) = step_from_afar(128)
    assert np.abs(eng.layout.states(step.w)[:, 5]).max() > 1e5
    assert solver._shortened(prep, step, x_hat, ref, tau, mu_prev, jac) is None
    c = eng.config
    sol = nmpc_rti.RtiSolver(eng).solve(x_hat, ref, tau, mu_prev, prep.w_bar, np.zeros(c.n_w), np.zeros(c.n_g),
                                        dtau_dnu=jac)
    assert sol.status == nmpc_ocp.FAILED and np.array_equal(sol.w, prep.w_bar)
    assert np.any(step.lam_x) or np.any(step.lam_g)         # the rejected step's multipliers
    assert not np.any(sol.lam_x) and not np.any(sol.lam_g)   # the given (zero) multipliers, not the step's


def test_bad_state_set_and_solver_options_are_named():
    with pytest.raises(ValueError, match="pitch_max and pitch_rate_max"):
        NMPC(solver="rti", pitch_max=0.1)
    with pytest.raises(ValueError, match="Gauss-Newton Hessian only"):
        NMPC(solver="sqp", hessian="exact")
    with pytest.raises(ValueError, match="pitch_rate_max must be"):
        NMPC(solver="rti", pitch_max=0.1, pitch_rate_max=-1.0)
    for solver in ("ipopt", "sqp"):
        with pytest.raises(ValueError, match="line_search shortens the RTI's step"):
            NMPC(solver=solver, line_search=True)


def solved_once_and_a_fresh_twin():
    """The workspace tests' start: two RTI solvers on one engine, the first after its first
    solve, and that solve shifted (the next step's linearisation point and multipliers)."""
    x_hat, ref, tau, mu_prev = problem()
    eng = nmpc_rti.RtiOcp(rti_config(solver="rti", max_iter=1))
    a, b = nmpc_rti.RtiSolver(eng), nmpc_rti.RtiSolver(eng)
    c = eng.config
    first = a.solve(x_hat, ref, tau, mu_prev, None, np.zeros(c.n_w), np.zeros(c.n_g))
    return (x_hat, ref, tau, mu_prev), eng, a, b, first, a.layout.shift(first.w), a.layout.shift(first.lam_x)


def assert_solved_as_by_the_fresh_twin(a, b, inputs, w0, lam_x, lam_g):
    after = a.solve(*inputs, w0, lam_x, lam_g)
    fresh = b.solve(*inputs, w0, lam_x, lam_g)
    assert after.status == nmpc_ocp.SOLVED and np.array_equal(after.w, fresh.w)


def test_a_workspace_that_failed_is_not_reused():
    """After DAQP ends a QP without an optimum (here: its iteration limit, set to 1, on a QP
    started cold), the next QP is solved as by a fresh solver, bit for bit."""
    inputs, eng, a, b, first, w0, lam_x = solved_once_and_a_fresh_twin()
    x_hat, ref, tau, mu_prev = inputs
    prep = eng.prepare(w0, ref, tau, mu_prev)
    a._load(prep)
    a.engine().iter_limit(1)
    z, lam, flag, _, _ = a._qp(prep, x_hat, ref, tau, mu_prev, np.zeros(eng.nz + eng.n_rows, dtype=np.int32))
    assert flag == -4
    assert_solved_as_by_the_fresh_twin(a, b, inputs, w0, lam_x, first.lam_g)


def test_a_qp_daqp_refuses_is_a_failed_solve_not_an_error():
    """A Hessian that is not positive definite (DAQP refuses it at set-up or update, and a
    workspace then solves garbage to "optimal") or not finite: the QP fails with DAQP's or our
    flag, nothing raises, and the next good QP is solved as by a fresh solver."""
    inputs, eng, a, b, first, w0, lam_x = solved_once_and_a_fresh_twin()
    x_hat, ref, tau, mu_prev = inputs
    sense = eng.active_set(lam_x, first.lam_g)
    for H in (-np.eye(eng.nz), np.full((eng.nz, eng.nz), np.nan)):
        bad = eng.prepare(w0, ref, tau, mu_prev)
        bad.H = H
        z, _, flag, _, _ = a._qp(bad, x_hat, ref, tau, mu_prev, sense)
        assert z is None and flag in (-5, nmpc_rti.DAQP_NOT_FINITE)
    assert_solved_as_by_the_fresh_twin(a, b, inputs, w0, lam_x, first.lam_g)


def test_the_fused_feedback_is_the_separate_calls_bit_for_bit():
    """With DAQP in C the RTI's feedback is one compiled call (``rti_kernel.Qp.step``); the
    separate calls (working set, QP, expansion), which a failed QP falls back to, give the
    same bits."""
    inputs, eng, a, b, first, w0, lam_x = solved_once_and_a_fresh_twin()
    if eng.kernel is None or not eng.kernel.qp_in_c:
        pytest.skip(f"no DAQP in C here: {eng.codegen_error or eng.kernel.qp_error}")
    x_hat, ref, tau, mu_prev = inputs
    x1 = x_hat + [0.002, -0.001, 0.001, 0.0, 0.01, 0.0]
    fused = a._step(eng.prepare(w0, ref, tau, mu_prev), x1, ref, tau, mu_prev, None, lam_x, first.lam_g)
    prep = eng.prepare(w0, ref, tau, mu_prev)
    g, bupper, blower, aff = eng.qp_vectors(prep, x1, ref, eng.stage_loads(w0, tau, None, x1[3:]), mu_prev)
    assert b._load(prep) == 1
    z, lam, flag, _ = b.engine().solve(g, bupper, blower, eng.active_set(lam_x, first.lam_g))
    assert fused.status == nmpc_ocp.SOLVED and flag == 1
    for got, want in zip(fused[1:7], (z, lam, aff, *eng.expand_with_multipliers(prep, z, lam, aff))):
        assert np.array_equal(got, want)


def test_without_casadis_daqp_the_compiled_step_uses_the_daqp_package(monkeypatch):
    """A CasADi without DAQP's headers and library: the library is built without the QP in
    C and the QP goes through the daqp package, to the same controls to rounding."""
    x_hat, ref, tau, mu_prev = problem()
    solvers = [nmpc_rti.RtiSolver(nmpc_rti.RtiOcp(rti_config(solver="rti", max_iter=1)))]
    monkeypatch.setattr(nmpc_rti.rti_kernel, "_casadi_daqp", lambda: None)
    solvers.append(nmpc_rti.RtiSolver(nmpc_rti.RtiOcp(rti_config(solver="rti", max_iter=1))))
    if solvers[0].ocp.kernel is None or not solvers[0].ocp.kernel.qp_in_c:
        pytest.skip("no compiled step with DAQP in C on this machine")
    assert solvers[1].ocp.kernel is not None and not solvers[1].ocp.kernel.qp_in_c
    assert isinstance(solvers[1].engine(), nmpc_rti.DaqpModel)
    c = solvers[0].config
    controls = []
    for s in solvers:
        first = s.solve(x_hat, ref, tau, mu_prev, None, np.zeros(c.n_w), np.zeros(c.n_g))
        w0 = s.layout.shift(first.w)
        x1 = s.layout.states(w0)[0] + [0.002, -0.001, 0.001, 0.0, 0.01, 0.0]
        s.prepare(w0, ref, tau, mu_prev)
        sol = s.solve(x1, ref, tau, mu_prev, w0, s.layout.shift(first.lam_x), first.lam_g)
        assert sol.status == nmpc_ocp.SOLVED
        controls.append(s.layout.controls(sol.w))
    np.testing.assert_allclose(controls[0], controls[1], rtol=0, atol=1e-10)
