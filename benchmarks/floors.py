"""The floors under issue 14's speed targets on this machine (not a test).

Each target is bounded below by work the project does not write: pythonfmu's C++ wrapper
and ctypes for every FMI call, and IPOPT (with MUMPS, through CasADi) for every NMPC solve.
This script measures those floors directly and prints what each target leaves once they
are paid:

1. **FMI call floor.** A no-op pythonfmu FMU (its ``get_real`` returns a list, ``set_real``
   and ``do_step`` return at once; built into a temporary folder) called through
   ``fmi2SetReal`` / ``fmi2GetReal`` / ``fmi2DoStep`` with n = 1 .. 500 values, as the
   master calls: the cost per call and per value. With the calls and values per step of a
   scenario's Gauss-Seidel schedule (``orchestrator.system``), the part of the master
   overhead that no adapter can avoid, against the target's budget (1.15 x the in-process
   loop of :mod:`orchestrator.inprocess`, measured here too).
2. **IPOPT solve floor.** The NMPC's problems of a closed loop in the W1 sea
   (:mod:`components.control.nmpc_loop`, true state and exact preview, paper weights) are
   recorded and solved again with the same warm starts, with the iteration cap at 0, 1, 2
   and 3 and unlimited: the cost of IPOPT's set-up, of its first iteration (MUMPS's
   symbolic analysis and first factorisation happen once per solve: CasADi calls
   ``OptimizeTNLP`` afresh each time and IPOPT's ``warm_start_same_structure`` needs the
   previous solve's factorisation, which CasADi does not keep) and of each later one; a
   two-variable NLP gives the floor of an IPOPT solve through CasADi whatever the problem.
   Also the same problems with the MUMPS options that change only rounding (no permuting
   or scaling, ``fast_step_computation``): how much the solver can give without changing
   the method.
3. **Bounds.** From the mean solve time: the real-time factor of a 600 s nmpc_W1 run if
   everything but the 6001 solves took no time, and the wall time of the 36-run paper study
   on two cores if its 12 NMPC runs were their solves alone.

With ``--run DIR`` (an NMPC run's results folder, e.g. from ``python -m orchestrator run
scenarios/nmpc_W1.toml``) and ``--study DIR`` (a study's folder, e.g. of ``python -m
orchestrator.study scenarios/paper.toml --seeds 4``) the bounds come from the solve times
that run or study recorded (``walltime.csv``) instead of the recorded problems.

    python benchmarks/floors.py [--steps 800] [--run DIR] [--study DIR] [--skip-fmu] [--skip-ipopt]

About a minute. The FMI figures carry the machine's load of the moment; the IPOPT ones are
medians over the recorded problems, the variants interleaved with the default.
"""
from __future__ import annotations

import argparse
import ctypes
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OVERHEAD_TARGET = 1.15          # issue 14, item 4
RTF_TARGET_IPOPT = 35.0         # issue 14, item 2
STUDY_TARGET_S = 180.0          # issue 14, item 5
SIZES = (1, 10, 100, 500)

NOOP_FMU = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class floors_noop(Fmi2Slave):
    """No model: what pythonfmu costs per call."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._out = [0.0] * {n}
        for i in range({n}):
            setattr(self, f"u{{i}}", 0.0)
            setattr(self, f"y{{i}}", 0.0)
            self.register_variable(Real(f"u{{i}}", causality=Fmi2Causality.input))
        for i in range({n}):
            self.register_variable(Real(f"y{{i}}", causality=Fmi2Causality.output))

    def set_real(self, vrs, values):
        pass

    def get_real(self, vrs):
        return self._out[:len(vrs)]

    def do_step(self, current_time, step_size):
        return True
'''


def _per_call_us(fn, n: int = 20000) -> float:
    for _ in range(500):
        fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def fmi_floor(tmp: Path):
    """Per-call and per-value cost (us) of fmi2SetReal, fmi2GetReal and fmi2DoStep on the
    no-op FMU: ({"set": (a, b), "get": (a, b)}, do_step us), cost = a + b n."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    n_max = max(SIZES)
    src = tmp / "floors_noop.py"
    src.write_text(NOOP_FMU.format(n=n_max))
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(src), "-d", str(tmp)],
                   check=True, capture_output=True)
    path = tmp / "floors_noop.fmu"
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp / "x")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="noop")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    dll, comp = fmu.dll, fmu.component
    rows = {"set": [], "get": []}
    for n in SIZES:
        vr_in = (ctypes.c_uint * n)(*range(n))
        vr_out = (ctypes.c_uint * n)(*range(n_max, n_max + n))
        val = (ctypes.c_double * n)()
        rows["set"].append(_per_call_us(lambda: dll.fmi2SetReal(comp, vr_in, n, val)))
        rows["get"].append(_per_call_us(lambda: dll.fmi2GetReal(comp, vr_out, n, val)))
    clock = [0.0]

    def step():
        dll.fmi2DoStep(comp, clock[0], 0.1, 1)
        clock[0] += 0.1
    do_step = _per_call_us(step)
    fmu.terminate()
    fmu.freeInstance()
    fits = {k: tuple(np.polyfit(SIZES, v, 1)[::-1]) for k, v in rows.items()}
    return rows, fits, do_step


def schedule_counts(scenario_path: Path):
    """Per step of the Gauss-Seidel schedule: (set calls, get calls, values set, values
    read, FMUs, each stepped once)."""
    from orchestrator import scenario as sc
    from orchestrator.system import build_system

    system = build_system(sc.load(scenario_path))
    s = system.schedule("gauss-seidel")
    n_set_calls = sum(bool(v.inputs) for v in s.visits) + sum(bool(late) for late in s.late.values())
    n_get_calls = sum(bool(v.outputs) for v in s.visits)
    n_set = sum(len(v.inputs) for v in s.visits) + sum(len(late) for late in s.late.values())
    n_get = sum(len(v.outputs) for v in s.visits)
    return n_set_calls, n_get_calls, n_set, n_get, len(s.order)


def in_process_step_ms(scenario_path: Path) -> float:
    from orchestrator import scenario as sc
    from orchestrator.inprocess import InProcessLoop

    scenario = sc.load(scenario_path)
    res = InProcessLoop(scenario).run()
    return 1e3 * res.cpu / scenario.experiment.n_steps


def record_problems(steps: int):
    """The NMPC's solver calls over ``steps`` steps of the W1 top leg (arguments as passed)."""
    from components.control import nmpc_loop as loop
    from components.control.nmpc import NMPC
    from components.reference.square import SquareMission
    from components.waves.field import WaveField

    controller = NMPC(timing=False)
    ocp = controller.ocp
    calls, solve = [], ocp._call

    def recording(*args):
        calls.append([np.array(a, copy=True) for a in args])
        return solve(*args)
    ocp._call = recording
    try:
        field = WaveField(sea_state="W1", wave_seed=1)
        mission = SquareMission(horizon=50)
        t0 = 300.0
        x0 = np.concatenate([mission.reference(t0), np.zeros(3)])
        loop.run(controller, mission, steps, t0=t0, x0=x0,
                 disturbance=loop.wave_disturbance(field), preview=loop.wave_preview(field, 51))
    finally:
        ocp._call = solve
    return ocp, calls


def solver_variant(ocp, ipopt=None):
    """The NMPC's compiled IPOPT solver with some of its IPOPT options changed."""
    from components.control import nmpc_ocp

    c = ocp.config
    # As TrackingOcp builds it (components.control.nmpc_ocp).
    base = {"print_level": 0, "sb": "yes", "max_iter": c.max_iter, "tol": c.tol,
            "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
            "warm_start_bound_frac": 1e-6, "warm_start_mult_bound_push": 1e-6, "mu_init": 1e-3}
    opts = {"print_time": False, "error_on_fail": False, "show_eval_warnings": False,
            "ipopt": {**base, **(ipopt or {})}}
    nlp, hess_lag = nmpc_ocp._nlp(c)
    return nmpc_ocp._SolverCall(nmpc_ocp._compiled_solver(c, nlp, hess_lag, opts))


def solve_times(call, problems):
    times, iters, sols = [], [], []
    for args in problems:
        t0 = time.perf_counter()
        w, lam_x, lam_g, stats = call(*args)
        times.append(time.perf_counter() - t0)
        iters.append(int(stats["iter_count"]))
        sols.append(np.concatenate([w, lam_x, lam_g]))
    return np.array(times), np.array(iters), np.array(sols)


def measured(folder: Path):
    """(solver seconds, loop seconds, steps) of one NMPC run's results folder."""
    import json

    header = (folder / "walltime.csv").read_text().splitlines()[0].split(",")
    col = next(i for i, h in enumerate(header) if h.endswith("stats.solve_time"))
    solve = np.loadtxt(folder / "walltime.csv", delimiter=",", skiprows=1, ndmin=2)[:, col]
    wall = json.loads((folder / "summary.json").read_text())["wall_time"]
    return float(solve.sum()), float(wall["loop"]), len(solve)


def tiny_nlp_ms() -> float:
    import casadi
    x = casadi.SX.sym("x", 2)
    s = casadi.nlpsol("tiny", "ipopt", {"x": x, "f": casadi.sumsqr(x - 1), "g": x[0] + x[1]},
                      {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}})
    times = []
    for _ in range(300):
        t0 = time.perf_counter()
        s(x0=0, lbg=-1, ubg=1)
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times[20:])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=800, help="NMPC steps to record (default 800)")
    p.add_argument("--run", type=Path, help="an NMPC run's results folder: bounds from its solve times")
    p.add_argument("--study", type=Path, help="a study's folder: the study bound from its runs")
    p.add_argument("--skip-fmu", action="store_true")
    p.add_argument("--skip-ipopt", action="store_true")
    args = p.parse_args(argv)

    if not args.skip_fmu:
        with tempfile.TemporaryDirectory(prefix="floors_") as tmp:
            rows, fits, do_step = fmi_floor(Path(tmp))
        print("FMI call floor (no-op pythonfmu FMU, us per call):")
        print("  values " + "".join(f"{n:>8d}" for n in SIZES))
        for k in ("set", "get"):
            print(f"  {k:6s} " + "".join(f"{v:8.2f}" for v in rows[k])
                  + f"    = {fits[k][0]:.2f} + {fits[k][1]:.4f} per value")
        print(f"  do_step {do_step:.2f} us")
        for name in ("cpd_W1", "nmpc_W1"):
            set_calls, get_calls, n_set, n_get, n_fmu = schedule_counts(ROOT / "scenarios" / f"{name}.toml")
            floor = (set_calls * fits["set"][0] + get_calls * fits["get"][0] + n_fmu * do_step
                     + n_set * fits["set"][1] + n_get * fits["get"][1])
            calls = set_calls + get_calls + n_fmu
            print(f"  {name}: {n_fmu} FMUs, {calls} FMI calls, {n_set} values set and {n_get} read per "
                  f"step: floor {floor:.1f} us per step")
            if name == "cpd_W1":
                plain = in_process_step_ms(ROOT / "scenarios" / "cpd_W1.toml")
                budget = (OVERHEAD_TARGET - 1.0) * plain * 1e3
                print(f"    in-process loop {plain:.3f} ms per step (CPU): the {OVERHEAD_TARGET} target allows "
                      f"{budget:.1f} us per step over it; the calls alone take {floor:.1f} us "
                      f"({floor / budget:.0%} of it), leaving {budget - floor:.1f} us for the master's "
                      f"exchange and recording and {n_fmu} adapters ({(budget - floor) / n_fmu:.1f} us each)")

    if not args.skip_ipopt:
        ocp, problems = record_problems(args.steps)
        problems = problems[1:]                       # the cold first solve is not typical
        print(f"\nIPOPT solve floor ({len(problems)} recorded NMPC problems, W1 sea, paper weights; ms):")
        base_t, base_it, base_sol = solve_times(ocp._call, problems)
        caps = {}
        for cap in (0, 1, 2, 3):
            caps[cap] = statistics.median(solve_times(solver_variant(ocp, {"max_iter": cap}), problems)[0]) * 1e3
        print("  iteration cap       0       1       2       3")
        print("  median        " + "".join(f"{caps[c]:8.3f}" for c in (0, 1, 2, 3)))
        print(f"  set-up {caps[0]:.3f}, first iteration {caps[1] - caps[0]:.3f}, each later one "
              f"{(caps[3] - caps[1]) / 2:.3f}")
        print(f"  unlimited: median {1e3 * np.median(base_t):.3f}, mean {1e3 * base_t.mean():.3f} "
              f"(median {int(np.median(base_it))} iterations, mean {base_it.mean():.2f})")
        print(f"  a two-variable NLP through CasADi: {tiny_nlp_ms():.3f} (6 iterations)")
        rounding = {"mumps_permuting_scaling": 0, "mumps_scaling": 0, "fast_step_computation": "yes"}
        var = solver_variant(ocp, rounding)
        pairs = []
        for _ in range(2):
            t_var, _, sol_var = solve_times(var, problems)
            t_base, _, _ = solve_times(ocp._call, problems)
            pairs.append(t_var.sum() / t_base.sum())
        print(f"  MUMPS without permuting/scaling, fast step computation: {statistics.median(pairs):.2f} of the "
              f"time; solutions differ by up to {np.abs(sol_var - base_sol).max():.1e} (rounding)")

        mean_s = base_t.mean()
        solves = 6001
        bound = 600.0 / (solves * mean_s)
        print(f"\nBounds (mean solve {1e3 * mean_s:.3f} ms on these problems):")
        print(f"  nmpc_W1, 600 s: the {solves} solves alone take {solves * mean_s:.1f} s, at most "
              f"{bound:.1f}x real time with nothing else (target {RTF_TARGET_IPOPT:g}x: "
              f"{'reachable' if bound > RTF_TARGET_IPOPT else 'out of reach'}); the rest of the loop "
              f"may take {max(0.0, 600.0 / RTF_TARGET_IPOPT - solves * mean_s):.1f} s "
              f"({max(0.0, 600.0 / RTF_TARGET_IPOPT - solves * mean_s) / 6000 * 1e3:.2f} ms per step)")
        study = 12 * solves * mean_s / 2
        print(f"  paper study, 36 runs on 2 cores: its 12 NMPC runs' solves alone {study:.0f} s of wall "
              f"(target {STUDY_TARGET_S:g} s for all 36 runs; the study's W2/W3 seas and sea seeds "
              f"need more iterations: --study)")
    if args.run:
        solve, loop, n = measured(args.run)
        print(f"\nRun {args.run}: {n} solves took {solve:.1f} s of its {loop:.1f} s loop "
              f"({600.0 / loop:.1f}x real time); with nothing else {600.0 / solve:.1f}x; for "
              f"{RTF_TARGET_IPOPT:g}x the rest may take {max(0.0, 600.0 / RTF_TARGET_IPOPT - solve):.1f} s, "
              f"it takes {loop - solve:.1f} s")
    if args.study:
        import json
        record = json.loads((args.study / "study.json").read_text())
        solve = other = 0.0
        for r in record["runs"]:
            folder = args.study / "runs" / r["key"]
            task = float(r.get("wall_s") or 0.0)
            if (folder / "walltime.csv").is_file():
                s_solve, _, _ = measured(folder)
                solve += s_solve
                other += task - s_solve
            else:
                other += task
        print(f"\nStudy {args.study}: {len(record['runs'])} runs, {solve + other:.0f} s of run time "
              f"({(solve + other) / 2:.0f} s on 2 cores); the NMPC solves {solve:.0f} s of it. For "
              f"{STUDY_TARGET_S:g} s on 2 cores everything else may take "
              f"{max(0.0, 2 * STUDY_TARGET_S - solve):.0f} s; it takes {other:.0f} s "
              f"({1 - max(0.0, 2 * STUDY_TARGET_S - solve) / other:.0%} would have to go)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
