"""The floors under issue 14's speed targets on this machine (not a test).

Each target is bounded below by work the project does not write: pythonfmu's C++ wrapper
and ctypes for every FMI call, and IPOPT (with MUMPS, through CasADi) for every NMPC solve.
This script measures those floors and prints what each target leaves once they are paid:

1. **FMI call floor.** A no-op pythonfmu FMU (its ``get_real`` returns a list, ``set_real``
   and ``do_step`` return at once; built into a temporary folder) called through
   ``fmi2SetReal`` / ``fmi2GetReal`` / ``fmi2DoStep`` as the master calls them, with the
   value counts of each call the master makes per step of a scenario's schedule
   (``orchestrator.system``: phase-1 visits, late inputs, one step per FMU; the fastest of
   three passes each). Against the master-overhead target's budget: 0.15 x the C-PD loop's
   CPU time per step in the plain in-process loop (:mod:`orchestrator.inprocess`).
2. **IPOPT solve floor.** The NMPC's problems of a closed loop in the W1 sea
   (:mod:`components.control.nmpc_loop`: true state, exact preview, paper weights; easier
   than a co-simulated run's, which has the EKF's estimate and the DSWP's prediction) are
   recorded and solved again from the same warm starts with the iteration cap at 0, 1, 2,
   3 and the NMPC's own: IPOPT's set-up, its first iteration and each later one. Every
   solve repeats the first iteration's extra work (the KKT system's symbolic analysis among
   it) because CasADi calls IPOPT's ``OptimizeTNLP`` afresh each time; IPOPT's
   ``warm_start_same_structure``, which would keep it, refuses (tried here too). Also the
   same problems with MUMPS options that change only rounding (no permuting or scaling,
   ``fast_step_computation``): what the solver gives without changing the method.
3. **Bounds**, with ``--run DIR`` (an NMPC run's results folder: ``python -m orchestrator run
   scenarios/nmpc_W1.toml --out DIR``) and ``--study DIR`` (a study's folder: ``python -m
   orchestrator.study scenarios/paper.toml --seeds 4 --out DIR``), from the solve times they
   recorded (``walltime.csv``): the real-time factor with nothing but the solves, and what
   the targets leave for everything else.

    python benchmarks/floors.py [--steps 800] [--run DIR] [--study DIR] [--skip-fmu] [--skip-ipopt]

About 20 s without ``--run``/``--study`` (they read folders). The FMI figures carry the
machine's load of the moment.
"""
from __future__ import annotations

import argparse
import ctypes
import json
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
STUDY_TARGET_S = 180.0          # issue 14, item 5: the 36-run paper study on two cores
STUDY_RUNS = 36
N_MAX = 1000                    # values of the no-op FMU's input and output blocks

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


def _per_call_us(fn, n: int = 5000, passes: int = 3) -> float:
    """The fastest of ``passes`` passes of ``n`` calls, in microseconds per call."""
    for _ in range(500):
        fn()
    best = float("inf")
    for _ in range(passes):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


class NoopFmu:
    """The no-op FMU, built and instantiated in ``tmp``; ``set_us(n)``, ``get_us(n)`` and
    ``step_us()`` time one call."""

    def __init__(self, tmp: Path):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        src = tmp / "floors_noop.py"
        src.write_text(NOOP_FMU.format(n=N_MAX))
        built = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(src), "-d", str(tmp)],
                               capture_output=True, text=True)
        if built.returncode != 0:
            raise SystemExit(f"pythonfmu build of the no-op FMU failed:\n{built.stdout}{built.stderr}")
        path = tmp / "floors_noop.fmu"
        md = read_model_description(str(path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp / "x")),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="noop")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self._clock = 0.0

    def set_us(self, n: int) -> float:
        dll, comp = self.fmu.dll, self.fmu.component
        vr, val = (ctypes.c_uint * n)(*range(n)), (ctypes.c_double * n)()
        return _per_call_us(lambda: dll.fmi2SetReal(comp, vr, n, val))

    def get_us(self, n: int) -> float:
        dll, comp = self.fmu.dll, self.fmu.component
        vr, val = (ctypes.c_uint * n)(*range(N_MAX, N_MAX + n)), (ctypes.c_double * n)()
        return _per_call_us(lambda: dll.fmi2GetReal(comp, vr, n, val))

    def step_us(self) -> float:
        dll, comp = self.fmu.dll, self.fmu.component

        def step():
            dll.fmi2DoStep(comp, self._clock, 0.1, 1)
            self._clock += 0.1
        return _per_call_us(step)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def schedule_calls(scenario_path: Path):
    """The FMI calls of one step of the scenario's schedule, as the master makes them
    (``orchestrator.master``, ``_loop``): (list of set-call sizes, list of get-call sizes,
    number of FMUs, each stepped once)."""
    from orchestrator import scenario as sc
    from orchestrator.system import build_system

    scenario = sc.load(scenario_path)
    system = build_system(scenario, log=None)
    s = system.schedule(scenario.experiment.algorithm)
    sets = [len(v.inputs) for v in s.visits if v.inputs] + [len(late) for late in s.late.values() if late]
    gets = [len(v.outputs) for v in s.visits if v.outputs]
    return sets, gets, len(s.order)


def in_process_cpu_ms(scenario_path: Path) -> float:
    """CPU time per step of the plain in-process loop, the median of three runs."""
    from orchestrator import scenario as sc
    from orchestrator.inprocess import InProcessLoop

    scenario = sc.load(scenario_path)
    return statistics.median(1e3 * InProcessLoop(scenario).run().cpu / scenario.experiment.n_steps
                             for _ in range(3))


def record_problems(steps: int):
    """The NMPC's solver calls over ``steps`` steps of the W1 sea from the top leg's start
    (t = 300 s; the mission's reference horizon of 50 rows, the preview's 51 rows, as the
    closed-loop tests use them), as passed to the solver."""
    from components.control import nmpc_loop as loop
    from components.control.nmpc import NMPC

    controller = NMPC(timing=False)
    ocp = controller.ocp
    calls, solve = [], ocp._call

    def recording(*args):
        calls.append([np.array(a, copy=True) for a in args])
        return solve(*args)
    ocp._call = recording
    try:
        loop.w1_top_leg(controller, steps)
    finally:
        ocp._call = solve
    return ocp, calls


def solver_variant(ocp, ipopt=None):
    """The NMPC's solver call, as ``TrackingOcp`` builds it, with some IPOPT options changed."""
    from components.control import nmpc_ocp

    variant = nmpc_ocp.TrackingOcp(ocp.config, ipopt=ipopt)
    if variant.compiled != ocp.compiled:
        raise SystemExit(f"the variant's NLP is {'' if variant.compiled else 'not '}compiled, the NMPC's is "
                         f"{'' if ocp.compiled else 'not'}: {variant.codegen_error or ocp.codegen_error}")
    return variant._call


def solve_all(call, problems):
    """(solve times s, iteration counts, return statuses, solutions w|lam_x|lam_g)."""
    times, iters, status, sols = [], [], [], []
    for args in problems:
        t0 = time.perf_counter()
        w, lam_x, lam_g, stats = call(*args)
        times.append(time.perf_counter() - t0)
        iters.append(int(stats["iter_count"]))
        status.append(str(stats.get("return_status")))
        sols.append(np.concatenate([w, lam_x, lam_g]))
    return np.array(times), np.array(iters), status, np.array(sols)


def tiny_nlp():
    """(median ms, iterations) of a two-variable NLP through CasADi's IPOPT, for scale."""
    import casadi
    x = casadi.SX.sym("x", 2)
    s = casadi.nlpsol("tiny", "ipopt", {"x": x, "f": casadi.sumsqr(x - 1), "g": x[0] + x[1]},
                      {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}})
    times = []
    for _ in range(300):
        t0 = time.perf_counter()
        s(x0=0, lbg=-1, ubg=1)
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times[20:]), int(s.stats()["iter_count"])


def measured(folder: Path):
    """(solver seconds, loop seconds, simulated seconds, solves) of an NMPC run's folder."""
    header = (folder / "walltime.csv").read_text().splitlines()[0].split(",")
    col = next(i for i, h in enumerate(header) if h.endswith("stats.solve_time"))
    solve = np.loadtxt(folder / "walltime.csv", delimiter=",", skiprows=1, ndmin=2)[:, col]
    summary = json.loads((folder / "summary.json").read_text())
    return float(solve.sum()), float(summary["wall_time"]["loop"]), float(summary["simulated_time"]), len(solve)


def fmu_part() -> None:
    # The schedules first, so that a stale project FMU is built here: once the no-op FMU is
    # loaded, its bundled pythonfmu (no binaries) is on sys.path and builds go to a fresh process.
    schedules = {name: schedule_calls(ROOT / "scenarios" / f"{name}.toml") for name in ("cpd_W1", "nmpc_W1")}
    with tempfile.TemporaryDirectory(prefix="floors_", ignore_cleanup_errors=True) as tmp:
        noop = NoopFmu(Path(tmp))
        sizes = (1, 10, 100, 1000)
        print("FMI call floor (no-op pythonfmu FMU, us per call, fastest of 3 passes):")
        print("  values  " + "".join(f"{n:>8d}" for n in sizes))
        print("  set     " + "".join(f"{noop.set_us(n):8.2f}" for n in sizes))
        print("  get     " + "".join(f"{noop.get_us(n):8.2f}" for n in sizes))
        step = noop.step_us()
        print(f"  do_step {step:.2f}")
        for name, (sets, gets, n_fmu) in schedules.items():
            floor = sum(noop.set_us(n) for n in sets) + sum(noop.get_us(n) for n in gets) + n_fmu * step
            print(f"  {name}: {n_fmu} FMUs, {len(sets) + len(gets) + n_fmu} FMI calls per step "
                  f"({sum(sets)} values set, {sum(gets)} read): {floor:.1f} us per step")
            if name == "cpd_W1":
                plain = in_process_cpu_ms(ROOT / "scenarios" / "cpd_W1.toml")
                budget = (OVERHEAD_TARGET - 1.0) * plain * 1e3
                left = budget - floor
                print(f"    the plain in-process loop: {plain:.3f} ms CPU per step, so the {OVERHEAD_TARGET} "
                      f"target allows {budget:.1f} us per step over it; the FMI calls alone take "
                      f"{floor / budget:.0%} of that, leaving {left:.1f} us per step ({left / n_fmu:.1f} us "
                      f"per FMU) for the master's exchange and recording and the adapters' work")
        noop.close()


def ipopt_part(steps: int) -> None:
    ocp, problems = record_problems(steps)
    if not ocp.compiled:
        print(f"\nIPOPT solve floor: skipped, the NMPC's problem is not compiled here ({ocp.codegen_error})")
        return
    problems = problems[1:]                       # the cold first solve is not typical
    print(f"\nIPOPT solve floor ({len(problems)} recorded NMPC problems, W1 sea, paper weights; ms):")
    base_t, base_it, _, base_sol = solve_all(ocp._call, problems)
    at_cap = {}
    for cap in (0, 1, 2, 3):
        t, it, _, _ = solve_all(solver_variant(ocp, {"max_iter": cap}), problems)
        at_cap[cap] = t
    full = base_it >= 3                            # problems that use every capped iteration
    med = {cap: 1e3 * np.median(t[full]) for cap, t in at_cap.items()}
    print("  iteration cap    0        1        2        3")
    print("  median     " + "".join(f"{med[c]:9.3f}" for c in (0, 1, 2, 3))
          + f"   ({full.sum()} problems of 3 or more iterations)")
    print(f"  set-up {med[0]:.3f}, first iteration {med[1] - med[0]:.3f}, each later one "
          f"{(med[3] - med[1]) / 2:.3f}")
    print(f"  uncapped: median {1e3 * np.median(base_t):.3f}, mean {1e3 * base_t.mean():.3f}; "
          f"iterations median {int(np.median(base_it))}, mean {base_it.mean():.2f}, fewest {base_it.min()}")
    _, _, status, _ = solve_all(solver_variant(ocp, {"warm_start_same_structure": "yes"}), problems[:3])
    print(f"  with warm_start_same_structure: {', '.join(sorted(set(status)))}")
    ms, it = tiny_nlp()
    print(f"  for scale, a two-variable NLP through CasADi (default options): {ms:.3f} ({it} iterations)")
    rounding = solver_variant(ocp, {"mumps_permuting_scaling": 0, "mumps_scaling": 0,
                                    "fast_step_computation": "yes"})
    ratios, diff, same_iters = [], 0.0, True
    for _ in range(2):                             # interleaved with the default
        t_var, it_var, _, sol_var = solve_all(rounding, problems)
        t_base, _, _, _ = solve_all(ocp._call, problems)
        ratios.append(t_var.sum() / t_base.sum())
        diff = max(diff, float(np.abs(sol_var - base_sol).max()))
        same_iters &= bool(np.array_equal(it_var, base_it))
    print(f"  MUMPS without permuting or scaling, fast step computation: {min(ratios):.2f}-{max(ratios):.2f} "
          f"of the time; solutions differ by up to {diff:.1e}; iteration counts "
          f"{'the same' if same_iters else 'differ'}")
    print(f"  (these problems are easier than a co-simulated run's: --run gives a run's own bound; "
          f"here the {steps} steps' mean solve would allow {1 / base_t.mean() / 10:.1f}x with nothing else)")


def run_part(folder: Path) -> None:
    solve, loop, simulated, n = measured(folder)
    allowed = simulated / RTF_TARGET_IPOPT
    print(f"\nRun {folder}: {n} solves took {solve:.1f} s of its {loop:.1f} s loop ({simulated / loop:.1f}x "
          f"real time); with nothing else {simulated / solve:.1f}x. {RTF_TARGET_IPOPT:g}x allows "
          f"{allowed:.1f} s, so {max(0.0, allowed - solve):.1f} s for everything but the solves, which took "
          f"{loop - solve:.1f} s ({1e3 * (loop - solve) / max(n - 1, 1):.2f} ms per step)")


def study_part(folder: Path) -> None:
    record = json.loads((folder / "study.json").read_text())
    solve = other = 0.0
    counted = skipped = 0
    for r in record["runs"]:
        task = r.get("wall_s")
        if task is None:                           # reused or not run: no time of this study
            skipped += 1
            continue
        counted += 1
        run = folder / "runs" / r["key"]
        s = measured(run)[0] if (run / "walltime.csv").is_file() else 0.0
        solve += s
        other += float(task) - s
    print(f"\nStudy {folder}: {counted} runs timed ({skipped} reused or not run, left out): {solve + other:.0f} s "
          f"of run time ({(solve + other) / 2:.0f} s on 2 cores), the NMPC solves {solve:.0f} s of it")
    if counted == STUDY_RUNS and other > 0:
        left = max(0.0, 2 * STUDY_TARGET_S - solve)
        print(f"  {STUDY_TARGET_S:g} s on 2 cores leaves {left:.0f} s of run time for everything but the "
              f"solves, which took {other:.0f} s ({1 - left / other:.0%} of it would have to go)")
    else:
        print(f"  (the {STUDY_TARGET_S:g} s target is for the {STUDY_RUNS}-run paper study)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=800, help="NMPC steps to record (default 800)")
    p.add_argument("--run", type=Path, help="an NMPC run's results folder: the bound from its solve times")
    p.add_argument("--study", type=Path, help="a study's folder: the study bound from its runs")
    p.add_argument("--skip-fmu", action="store_true", help="no FMI call floor")
    p.add_argument("--skip-ipopt", action="store_true", help="no IPOPT solve floor")
    args = p.parse_args(argv)
    if not args.skip_fmu:
        fmu_part()
    if not args.skip_ipopt:
        ipopt_part(args.steps)
    if args.run:
        run_part(args.run)
    if args.study:
        study_part(args.study)
    return 0


if __name__ == "__main__":
    sys.exit(main())
