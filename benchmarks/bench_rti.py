"""The RTI and SQP solvers of the NMPC against IPOPT (not a test): the QP engine's choice on
the NMPC's own QPs, the time per step, and the converged SQP against IPOPT.

The problems are recorded from the in-process closed loop (``components.control.nmpc_loop``:
true state, the W1 sea's own load as preview, paper weights) from the top leg's start
(t = 300 s), as ``benchmarks/floors.py`` records IPOPT's, with the RTI controller.

1. **QP engines** on the recorded QPs of the RTI (each from the previous step's active set):
   the condensed QP (61 variables, simple bounds, one row) by DAQP through its own workspace
   (the NMPC's engine: H and A loaded in the preparation, then gradient, bounds and working
   set), by DAQP and qpOASES through CasADi's ``conic``, and the multiple-shooting QP
   (stage-wise: the state augmented with the previous control for the delta-mu cost; the
   terminal row without its slack, which is inactive on these problems) by HPIPM through
   ``conic`` with its OCP structure (N, nx, nu, ng). Median and p99 CPU time per QP
   and the largest difference from DAQP's solution.
2. **Per step**, the recorded inputs replayed to fresh controllers, interleaved step by step
   (RTI, with and without ``line_search``, and SQP on the compiled path and on the numpy path,
   IPOPT: the same minutes): the
   thread CPU time and wall time of ``output`` and ``advance`` together (the RTI's
   preparation runs in ``advance``, its feedback in ``output``), median and p99; the RTI
   solver's step (its preparation and feedback) per phase, median and p99; the controls of
   the two paths against each other.
3. **SQP against IPOPT** on the same problems (each solver warm-started from its own
   previous solution): the first control's difference relative to IPOPT's largest component,
   with IPOPT's default tolerance (1e-6) and tight (1e-10).

    python benchmarks/bench_rti.py [--steps 600] [--skip-engines]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TARGET_STEP_MS = 0.25        # issue 24: RTI median step
TARGET_P99_MS = 1.0
TARGET_SQP_MS = 0.6


def closed_loop_inputs(steps: int, solver: str = "rti"):
    """The NMPC's input dicts and the RTI's QP calls over ``steps`` steps of the W1 loop."""
    from components.control import nmpc_loop as loop
    from components.control import nmpc_rti
    from components.control.nmpc import NMPC

    controller = NMPC(solver=solver, timing=False)
    inputs, qps, problems = [], [], []
    output, step, solve = controller.output, nmpc_rti.RtiSolver._step, nmpc_rti.RtiSolver.solve

    def recording_output(t, given):
        inputs.append((t, {k: np.array(v, copy=True) for k, v in given.items()}))
        return output(t, given)

    def recording_step(self, prep, x_hat, ref, tau_E, mu_prev, jac, lam_x, lam_g):
        loads = self.ocp.stage_loads(prep.w_bar, tau_E, jac, x_hat[3:])
        qps.append((prep, x_hat.copy(), ref.copy(), loads, mu_prev.copy(), self.ocp.active_set(lam_x, lam_g)))
        return step(self, prep, x_hat, ref, tau_E, mu_prev, jac, lam_x, lam_g)

    def recording_solve(self, x_hat, ref, tau_E, mu_prev, w0, lam_x0, lam_g0, dtau_dnu=None):
        problems.append((np.array(x_hat), np.array(ref), np.array(tau_E), np.array(mu_prev)))
        return solve(self, x_hat, ref, tau_E, mu_prev, w0, lam_x0, lam_g0, dtau_dnu)

    controller.output = recording_output
    nmpc_rti.RtiSolver._step, nmpc_rti.RtiSolver.solve = recording_step, recording_solve
    try:
        loop.w1_top_leg(controller, steps)
    finally:
        nmpc_rti.RtiSolver._step, nmpc_rti.RtiSolver.solve = step, solve
    # The loop reads each output once and steps; one problem per step.
    return controller, inputs, qps[1:], problems


def _stats(x_s) -> str:
    ms = np.asarray(x_s) * 1e3
    return f"median {np.median(ms):7.3f}  p99 {np.percentile(ms, 99):7.3f}  max {ms.max():7.2f} ms"


class ConicCall:
    """A ``casadi.conic`` solver called in place through ``Function.buffer()``."""

    def __init__(self, solver):
        self.solver = solver
        self._buffer, self._eval = solver.buffer()
        self.args = {}
        for i in range(solver.n_in()):
            a = np.zeros(solver.sparsity_in(i).nnz())
            self._buffer.set_arg(i, memoryview(a))
            self.args[solver.name_in(i)] = a
        self.res = {}
        for i in range(solver.n_out()):
            a = np.zeros(solver.sparsity_out(i).nnz())
            self._buffer.set_res(i, memoryview(a))
            self.res[solver.name_out(i)] = a

    def __call__(self, **values):
        for k, v in values.items():
            self.args[k][:] = v
        self._eval()
        return self.res["x"].copy(), bool(self._buffer.stats().get("success", False))


def condensed_qps(ocp, qps):
    """(H, g, A, lb, ub, lba, uba, sense) of each recorded QP as the NMPC's engine solves it."""
    out = []
    for prep, x_hat, ref, loads, mu_prev, sense in qps:
        g, b_up, _ = ocp.qp_data(prep, x_hat, ref, loads, mu_prev)
        out.append((prep.H, g, prep.A, prep.lb, prep.ub, np.full(ocp.n_rows, -1e30), b_up, sense))
    return out


def engine_part(controller, qps) -> None:
    import casadi
    import daqp
    from components.control.nmpc_rti import DAQP_ACTIVE, DAQP_LOWER
    ocp = controller.ocp.ocp
    data = condensed_qps(ocp, qps)
    print(f"\nQP engines on {len(data)} recorded RTI QPs (W1 loop, paper weights; CPU time per QP):")
    # DAQP, the NMPC's engine.
    m = daqp.Model()
    H, g, A, lb, ub, lba, uba, sense = data[0]
    m.setup(H, g, A, np.concatenate([ub, uba]), np.concatenate([lb, lba]), sense.copy())
    prep_t, fb_t, ref_x, active = [], [], [], []
    for H, g, A, lb, ub, lba, uba, sense in data:
        t0 = time.thread_time()
        m.update(H=H, A=A)
        t1 = time.thread_time()
        m.update(f=g, bupper=np.concatenate([ub, uba]), blower=np.concatenate([lb, lba]), sense=sense.copy())
        x, _, flag, info = m.solve()
        t2 = time.thread_time()
        prep_t.append(t1 - t0)
        fb_t.append(t2 - t1)
        ref_x.append(np.array(x))
        active.append(int(np.count_nonzero(info["lam"])))
    print(f"  DAQP (own workspace, warm):  H, A {_stats(prep_t)}")
    print(f"                               f, b, solve {_stats(fb_t)}; together {_stats(np.add(prep_t, fb_t))}")
    print(f"                               active constraints median {np.median(active):.0f}")
    dense = {"h": casadi.Sparsity.dense(ocp.nz, ocp.nz), "a": casadi.Sparsity.dense(ocp.n_rows, ocp.nz)}
    for name, opts in (("daqp", {}), ("qpoases", {"printLevel": "none", "sparse": False})):
        call = ConicCall(casadi.conic(f"cond_{name}", name, dense, {"error_on_fail": False, **opts}))
        times, err, fails = [], 0.0, 0
        for (H, g, A, lb, ub, lba, uba, sense), x_ref in zip(data, ref_x):
            lam0 = np.where(sense & DAQP_ACTIVE, np.where(sense & DAQP_LOWER, -1.0, 1.0), 0.0)
            t0 = time.thread_time()
            x, ok = call(h=H.ravel(order="F"), g=g, a=A.ravel(order="F"), lbx=lb, ubx=ub,
                         lba=np.maximum(lba, -1e20), uba=uba, lam_x0=lam0[:ocp.nz], lam_a0=lam0[ocp.nz:])
            times.append(time.thread_time() - t0)
            fails += not ok
            err = max(err, float(np.abs(x - x_ref).max()))
        print(f"  {name} via casadi.conic (condensed): {_stats(times)}; max |x - DAQP's| {err:.1e}; failures {fails}")
    hpipm_part(ocp, qps, ref_x)


def hpipm_part(ocp, qps, ref_x, check=None) -> None:
    """The multiple-shooting QP by HPIPM through casadi.conic (module docstring)."""
    import casadi
    c, N = ocp.config, ocp.config.N
    nxa, nu = 9, 3                     # [x (6), mu_prev (3)], mu
    n_stage = nxa + nu
    nv = n_stage * N + nxa             # ..., x_N (the terminal row hard: its slack is inactive here)
    W = ocp.W.reshape(N, 3)
    times, err, fails = [], 0.0, 0
    call = None
    for (prep, x_hat, ref, loads, mu_prev, sense), x_ref in zip(qps, ref_x):
        lay = ocp.layout
        X, U = lay.states(prep.w_bar), lay.controls(prep.w_bar)
        xn, A, B, D = ocp.linearise(prep.w_bar, loads)
        gaps = xn - X[1:]
        H = np.zeros((nv, nv))
        g = np.zeros(nv)
        rows, lba, uba = [], [], []
        lbx, ubx = np.full(nv, -np.inf), np.full(nv, np.inf)
        ix = lambda k: n_stage * k                       # noqa: E731
        iu = lambda k: n_stage * k + nxa                 # noqa: E731
        # Cost on dw: pose errors of stages 1..N, R on mu, R_delta on mu - previous mu.
        for k in range(N):
            for i in range(3):
                j = ix(k + 1) + i
                H[j, j] += 2 * W[k, i]
                g[j] += 2 * W[k, i] * (X[k + 1, i] - ref[k, i])
            for i in range(3):
                u, p = iu(k) + i, ix(k) + 6 + i
                H[u, u] += 2 * (c.R[i] + c.R_delta[i])
                H[p, p] += 2 * c.R_delta[i]
                H[u, p] -= 2 * c.R_delta[i]
                H[p, u] -= 2 * c.R_delta[i]
                pbar = mu_prev[i] if k == 0 else U[k - 1, i]
                g[u] += 2 * c.R[i] * U[k, i] + 2 * c.R_delta[i] * (U[k, i] - pbar)
                g[p] -= 2 * c.R_delta[i] * (U[k, i] - pbar)
            lbx[iu(k):iu(k) + 3] = -1 - U[k]
            ubx[iu(k):iu(k) + 3] = 1 - U[k]
            # Dynamics: dx_{k+1} = A dx_k + B du_k + c_k; dp_{k+1} = du_k.
            for i in range(6):
                row = np.zeros(nv)
                row[ix(k):ix(k) + 6] = A[k, i]
                row[iu(k):iu(k) + 3] = B[k, i]
                row[ix(k + 1) + i] = -1.0
                rows.append(row)
                lba.append(-gaps[k, i])
                uba.append(-gaps[k, i])
            for i in range(3):
                row = np.zeros(nv)
                row[iu(k) + i] = 1.0
                row[ix(k + 1) + 6 + i] = -1.0
                rows.append(row)
                lba.append(0.0)            # the previous control of stage k + 1 is u_k
                uba.append(0.0)
        # Initial state: dx_0 = x_hat - x_bar_0, the previous mu relative to u_bar_{-1}.
        lbx[:6] = ubx[:6] = x_hat - X[0]
        lbx[6:9] = ubx[6:9] = 0.0
        row = np.zeros(nv)
        row[ix(N):ix(N) + 2] = 2 * prep.a_f
        d = prep.a_f
        rows.append(row)
        lba.append(-np.inf)
        uba.append(c.terminal_radius ** 2 + prep.w_bar[lay.s] - d @ d)
        Am = np.array(rows)
        if call is None:
            # The structure (not the values: a zero of this step is a nonzero of another):
            # A's blocks as built, H's stage blocks.
            mask_A = np.zeros_like(Am)
            for k in range(N):
                r0 = 9 * k
                mask_A[r0:r0 + 6, ix(k):ix(k) + 6] = 1
                mask_A[r0:r0 + 6, iu(k):iu(k) + 3] = 1
                mask_A[r0 + 6:r0 + 9, iu(k):iu(k) + 3] = np.eye(3)
                mask_A[r0:r0 + 9, ix(k + 1):ix(k + 1) + 9] = np.eye(9)
            mask_A[-1, ix(N):ix(N) + 2] = 1
            mask_H = (H != 0).astype(float)
            sp_A = casadi.sparsify(casadi.DM(mask_A)).sparsity()
            sp_H = casadi.sparsify(casadi.DM(mask_H)).sparsity()
            opts = {"N": N, "nx": [nxa] * (N + 1), "nu": [nu] * N + [0], "ng": [0] * N + [1],
                    "error_on_fail": False, "hpipm": {"iter_max": 100, "warm_start": 0}}
            try:
                call = ConicCall(casadi.conic("ms_hpipm", "hpipm", {"h": sp_H, "a": sp_A}, opts))
            except RuntimeError as e:
                print(f"  hpipm via casadi.conic (multiple shooting): refused the structure: {str(e)[:200]}")
                return
        h_nz = casadi.DM(H)[sp_H].nonzeros()
        a_nz = casadi.DM(Am)[sp_A].nonzeros()
        t0 = time.thread_time()
        x, ok = call(h=h_nz, g=g, a=a_nz, lbx=np.maximum(lbx, -1e20), ubx=np.minimum(ubx, 1e20),
                     lba=np.maximum(lba, -1e20), uba=np.minimum(uba, 1e20))
        times.append(time.thread_time() - t0)
        fails += not ok
        du = np.concatenate([x[iu(k):iu(k) + 3] for k in range(N)])
        err = max(err, float(np.abs(du - x_ref[:ocp.n_u]).max()))
        if check is not None:           # the same sparse QP by DAQP (dense): the formulation's check
            import daqp
            xs, _, flag, _ = daqp.solve(H, g, np.vstack([np.eye(nv), Am])[nv:], np.concatenate(
                [np.minimum(ubx, 1e30), np.minimum(uba, 1e30)]), np.concatenate([np.maximum(lbx, -1e30),
                                                                                  np.maximum(lba, -1e30)]))
            check.append(float(np.abs(np.concatenate([xs[iu(k):iu(k) + 3] for k in range(N)])
                                      - x_ref[:ocp.n_u]).max()))
    print(f"  hpipm via casadi.conic (multiple shooting, N = {N}): {_stats(times)}; max |du - DAQP's| "
          f"{err:.1e}; failures {fails}")


class Phases:
    """Thread CPU time per step of wrapped methods, summed by label (``step`` set by the
    caller: step k's solver work is the preparation in advance(k - 1) and the feedback in
    output(k))."""

    def __init__(self):
        self.step = 0
        self.times = {}

    def wrap(self, obj, name: str, label: str) -> None:
        inner = getattr(obj, name)
        log = self.times.setdefault(label, {})

        def timed(*args, **kw):
            t0 = time.thread_time()
            try:
                return inner(*args, **kw)
            finally:
                log[self.step] = log.get(self.step, 0.0) + time.thread_time() - t0
        setattr(obj, name, timed)

    def per_step(self, label: str, steps) -> np.ndarray:
        log = self.times.get(label, {})
        return np.array([log.get(k, 0.0) for k in steps])


def rti_phases(controller, phases: Phases) -> None:
    """Wrap the RTI / SQP solver of an NMPC (its own instances: each controller apart)."""
    solver, ocp = controller.ocp, controller.ocp.ocp
    for obj, name, label in ((solver, "prepare", "preparation"), (solver, "solve", "solve"),
                             (solver, "_load", "H into DAQP"), (solver, "_step", "QP"),
                             (solver, "_shortened", "line search"),
                             (ocp, "prepare", "linearisation, condensing, H")):
        phases.wrap(obj, name, label)


def step_part(inputs) -> None:
    """Per step, interleaved: the RTI and the converged SQP on the compiled path and on the
    numpy path (``nmpc_rti.RtiOcp(compiled_step=False)``, the fallback without a compiler),
    and IPOPT; per phase for the RTI."""
    from components.control import nmpc_rti
    from components.control.nmpc import NMPC
    names = ("rti", "rti line search", "rti numpy", "sqp", "sqp numpy", "ipopt")
    controllers = {s: NMPC(solver=s.split()[0], timing=False, line_search=s == "rti line search") for s in names}
    for s in ("rti numpy", "sqp numpy"):
        c = controllers[s]
        c.ocp = nmpc_rti.RtiSolver(nmpc_rti.RtiOcp(c.config, compiled_step=False))
    phases = {s: Phases() for s in names if s != "ipopt"}
    for s, p in phases.items():
        rti_phases(controllers[s], p)
    cpu = {s: [] for s in controllers}
    wall = {s: [] for s in controllers}
    mu = {s: [] for s in controllers}
    feedback = {s: [] for s in controllers}
    for k, (t, given) in enumerate(inputs[:-1]):
        for s, c in controllers.items():
            if s in phases:
                phases[s].step = k
            w0, c0 = time.perf_counter(), time.thread_time()
            mu[s].append(c.output(t, given)["mu"])
            c1 = time.thread_time()
            if s in phases:
                phases[s].step = k + 1
            c.advance(t, 0.1, given)
            cpu[s].append(time.thread_time() - c0)
            wall[s].append(time.perf_counter() - w0)
            feedback[s].append(c1 - c0)
    n = len(inputs) - 1
    steps = range(1, n)                      # the first solve (a converged SQP) aside
    print(f"\nPer step ({n - 1} steps of the W1 loop's inputs replayed, interleaved; thread CPU time):")
    for s in controllers:
        print(f"  {s:15s} NMPC output + advance  {_stats(np.array(cpu[s])[1:])}; wall median "
              f"{np.median(wall[s][1:]) * 1e3:.3f} ms")
    for s in ("rti numpy", "sqp numpy"):
        d = np.abs(np.array(mu[s]) - np.array(mu[s.split()[0]])).max()
        print(f"  {s}: largest difference of mu from the compiled path's {d:.1e}")
    for s in ("rti", "rti line search", "rti numpy"):
        p = phases[s]
        solver = p.per_step("preparation", steps) + p.per_step("solve", steps)
        print(f"\n  {s}: solver step (preparation in advance + feedback in output)  {_stats(solver)}")
        prep = p.per_step("linearisation, condensing, H", steps)
        load = p.per_step("H into DAQP", steps)
        qp = p.per_step("QP", steps)
        ls = p.per_step("line search", steps)
        rows = (("linearisation, condensing, H", prep), ("H into DAQP (its factorisation)", load),
                ("feedback QP: working set, gradient, bounds, DAQP's warm-started solve, expansion", qp),
                *((("line search: the merit function at the point and along the step", ls),) if ls.any() else ()),
                ("the rest (Python around them)", solver - prep - load - qp - ls))
        for label, x in rows:
            print(f"    {label}: {_stats(x)}")
        print(f"    NMPC feedback (output) {_stats(np.array(feedback[s])[1:])}")
    for s in ("sqp", "sqp numpy"):
        p = phases[s]
        print(f"  {s}: solver step {_stats(p.per_step('solve', steps))}")
    med = {s: np.median(cpu[s][1:]) for s in controllers}
    solver_med = {s: np.median(phases[s].per_step("preparation", steps) + phases[s].per_step("solve", steps))
                  for s in ("rti", "rti line search", "rti numpy")}
    print(f"\n  NMPC step median CPU: IPOPT / RTI {med['ipopt'] / med['rti']:.1f}x, IPOPT / SQP "
          f"{med['ipopt'] / med['sqp']:.1f}x; RTI with / without the line search: solver step "
          f"{solver_med['rti line search'] / solver_med['rti']:.2f}x; numpy path / compiled: RTI solver step "
          f"{solver_med['rti numpy'] / solver_med['rti']:.2f}x, NMPC step {med['rti numpy'] / med['rti']:.2f}x, "
          f"SQP {med['sqp numpy'] / med['sqp']:.2f}x")
    print(f"  targets: RTI median <= {TARGET_STEP_MS} ms, p99 <= {TARGET_P99_MS} ms; SQP median <= {TARGET_SQP_MS} ms")


def sqp_vs_ipopt(problems) -> None:
    from components.control import nmpc_rti
    from components.control.nmpc_ocp import OcpConfig, TrackingOcp, SOLVED
    sqp = nmpc_rti.RtiSolver(nmpc_rti.rti_ocp(OcpConfig(solver="sqp", hessian="gauss-newton", max_iter=50,
                                                          tol=1e-8, tol_du=1e-8)))
    ipopts = {tol: TrackingOcp(OcpConfig(tol=tol)) for tol in (1e-6, 1e-10)}
    lay = sqp.layout
    warm = {k: None for k in ["sqp", *ipopts]}
    rel = {tol: [] for tol in ipopts}
    its = []
    for x_hat, ref, tau, mu_prev in problems[1:]:
        c = sqp.config
        prev = warm["sqp"]
        s = sqp.solve(x_hat, ref, tau, mu_prev, None if prev is None else lay.shift(prev.w),
                      np.zeros(c.n_w) if prev is None else lay.shift(prev.lam_x),
                      np.zeros(c.n_g) if prev is None else prev.lam_g)
        warm["sqp"] = s
        its.append(s.iterations)
        for tol, ip in ipopts.items():
            prev = warm[tol]
            w0 = (lay.pack(np.repeat(x_hat[None], c.N + 1, 0), np.zeros((c.N, 3))) if prev is None
                  else lay.shift(prev.w))
            w0[lay.x[0]] = x_hat
            r = ip.solve(x_hat, ref, tau, mu_prev, w0, np.zeros(c.n_w) if prev is None else lay.shift(prev.lam_x),
                         np.zeros(c.n_g) if prev is None else prev.lam_g)
            warm[tol] = r
            if r.status == SOLVED and s.status == SOLVED:
                u, u_ip = lay.controls(s.w)[0], lay.controls(r.w)[0]
                rel[tol].append(np.abs(u - u_ip).max() / max(np.abs(u_ip).max(), 1e-12))
    print(f"\nConverged SQP against IPOPT on {len(problems) - 1} recorded problems (first control, "
          f"|du|_inf / |u_ipopt|_inf): SQP iterations median {np.median(its):.0f}, max {max(its)}")
    for tol, r in rel.items():
        r = np.array(r)
        print(f"  IPOPT tol {tol:g}: median {np.median(r):.1e}, max {r.max():.1e}, "
              f"{np.mean(r <= 1e-6) * 100:.1f} % within 1e-6 ({len(r)} problems both solved)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=600, help="closed-loop steps to record (default 600)")
    p.add_argument("--skip-engines", action="store_true", help="skip the QP engines' comparison")
    args = p.parse_args(argv)
    controller, inputs, qps, problems = closed_loop_inputs(args.steps)
    if not args.skip_engines:
        engine_part(controller, qps)
    step_part(inputs)
    sqp_vs_ipopt(problems)
    return 0


if __name__ == "__main__":
    sys.exit(main())
