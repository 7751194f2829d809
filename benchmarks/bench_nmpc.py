"""Speed of the NMPC (not a test): solve time per step and the wall time of whole runs.

For each solver (IPOPT, the paper's, and the fast option, the SQP method with qrqp and the
Gauss-Newton Hessian), and for each evaluation backend (``codegen``: the NLP compiled to C,
the default, and CasADi's virtual machine), the scenario (default ``scenarios/nmpc_W2.toml``:
600 s, the W2 sea, the DSWP preview, 6000 solves) is co-simulated with the NMPC FMU's
``solver`` and ``codegen`` parameters overridden, and reported:

* the solve time per step, ``stats.solve_time`` (wall clock inside the FMU), median, p95 and
  max over the whole run and over the mission [warmup, stop]; iterations (median, max);
  fallbacks;
* the run's wall time (the stepping loop, and the whole run with instantiation and results),
  its process CPU time (``loop_cpu``, which other load on the machine disturbs less), the
  real-time factor, and the NMPC FMU's share of the loop;
* per solver, the ratio of the backends' median solve times and loop wall times.

The compiled library is built before the timed run (the disk cache), so the runs time the
solves, not the compiler.

``--inprocess`` also times the solves in-process (``components.control.nmpc_loop``: the
vehicle, the W2 sea and its own load as preview, no FMI) with both the wall clock and the
thread CPU time per solve, which tells a slow solver from a busy machine.

Targets on the reference machine: IPOPT median <= 5 ms, the fast option median <= 2 ms; a
full 600 s NMPC run at least 35x faster than real time with IPOPT, 60x with the SQP method
(issue 14); with the real-time iteration (``--solvers rti``) at least 3x faster than with
IPOPT and within 1.3x of the FF's run in the same minutes (issue 24: ``--vs-ff`` runs the
scenario's FF twin, ``ff_<case>.toml``, before each NMPC run, and prints the loop CPU ratios).

    python benchmarks/bench_nmpc.py [SCENARIO] [--solvers ipopt sqpmethod rti sqp] [--codegen on off]
                                    [--inprocess] [--vs-ff] [--fmu-dir DIR]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator import scenario as sc  # noqa: E402
from orchestrator.run import run  # noqa: E402

TARGET_MEDIAN_MS = {"ipopt": 5.0, "sqpmethod": 2.0, "rti": 0.25, "sqp": 0.6}
RTF_TARGET = {"ipopt": 35.0, "sqpmethod": 60.0}   # issue 14, whole 600 s run
RTI_VS_IPOPT, RTI_VS_FF = 3.0, 1.3                # issue 24: loop time ratios
STATS = ("solve_time", "iterations", "status", "fallback", "fallbacks")


def with_solver(scenario, instance: str, solver: str, codegen: bool = True):
    """The scenario with the NMPC instance's ``solver`` and ``codegen`` parameters set."""
    spec = scenario.fmus[instance]
    fmus = dict(scenario.fmus)
    fmus[instance] = dataclasses.replace(
        spec, parameters={**spec.parameters, "solver": solver, "codegen": codegen})
    return dataclasses.replace(scenario, fmus=fmus)


def nmpc_instance(scenario) -> str:
    names = [n for n, spec in scenario.fmus.items() if spec.fmu == "NMPC"]
    if len(names) != 1:
        raise SystemExit(f"scenario {scenario.name} must have exactly one NMPC instance, has {names}")
    return names[0]


def read_stats(csv: Path, instance: str):
    """The time and the stats columns of a run; the wall-clock solve times are in the
    walltime.csv beside timeseries.csv (orchestrator.observers.WALL_CLOCK_NAMES)."""
    header, data = [], []
    for path in (csv, csv.parent / "walltime.csv"):
        if path.is_file():
            with open(path) as f:
                header.append(f.readline().strip().split(","))
            data.append(np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2))
    cols = {}
    for name in STATS:
        full = f"{instance}.stats.{name}"
        found = [(h, d) for h, d in zip(header, data) if full in h]
        if not found:
            raise SystemExit(f"{csv} does not record {full}: add '{instance}.stats' to output.record")
        h, d = found[0]
        cols[name] = d[:, h.index(full)]
    return data[0][:, 0], cols


def describe(ms: np.ndarray) -> str:
    return f"median {np.median(ms):6.2f}  p95 {np.percentile(ms, 95):6.2f}  max {ms.max():7.1f} ms"


BACKENDS = {"on": True, "off": False}
BACKEND_NAMES = {True: "compiled", False: "virtual machine"}


def nmpc_model(scenario, instance: str):
    """The NMPC model of the scenario's instance, built in-process from its parameters."""
    from components.control.nmpc_fmu import NMPC as NmpcSlave
    from orchestrator.inprocess import declared_parameters
    from orchestrator.scenario import resolve_parameters
    values = resolve_parameters(scenario, instance, declared_parameters(NmpcSlave), "NMPC")
    return NmpcSlave.make_model(values)


def ff_twin(scenario_path: Path):
    """The FF scenario of the NMPC scenario's sea (``ff_W1.toml`` for ``nmpc_W1.toml``)."""
    case = scenario_path.stem.split("_")[-1]
    path = scenario_path.parent / f"ff_{case}.toml"
    if not path.is_file():
        raise SystemExit(f"--vs-ff: no {path} beside {scenario_path}")
    return sc.load(path)


def cosimulation(scenario, solvers, backends, fmu_dir, ff=None) -> None:
    instance = nmpc_instance(scenario)
    exp = scenario.experiment
    simulated = exp.stop - exp.start
    medians, loops, cpus, ff_cpus = {}, {}, {}, {}
    with tempfile.TemporaryDirectory(prefix="bench_nmpc_") as tmp:
        for solver in solvers:
            for codegen in backends:
                if ff is not None:          # the FF's run in the same minutes
                    ff_out = run(ff, out_dir=Path(tmp) / f"ff_{solver}_{codegen}", fmu_dir=fmu_dir, figures=False)
                    ff_cpus[solver, codegen] = ff_out.result.wall.get("loop_cpu", float("nan"))
                    print(f"\n{ff.name}: loop {ff_out.result.wall['loop']:.1f} s wall, "
                          f"{ff_cpus[solver, codegen]:.1f} s CPU")
                s = with_solver(scenario, instance, solver, codegen)
                label = f"{solver}, {BACKEND_NAMES[codegen]}"
                if codegen and not nmpc_model(s, instance).ocp.compiled:
                    print(f"\n{label}: skipped, the NLP could not be compiled (see the warning)")
                    continue
                folder = Path(tmp) / f"{solver}_{codegen}"
                t0 = time.perf_counter()
                out = run(s, out_dir=folder, fmu_dir=fmu_dir, figures=False)
                whole = time.perf_counter() - t0
                if not out.ok:
                    print(f"{label}: run failed: {out.result.message}")
                    continue
                t, st = read_stats(folder / "timeseries.csv", instance)
                ms = st["solve_time"] * 1e3
                mission = t >= exp.warmup - 1e-6 * exp.step
                wall = out.result.wall
                m = out.summary.get("metrics") or {}
                medians[solver, codegen], loops[solver, codegen] = np.median(ms), wall["loop"]
                cpus[solver, codegen] = wall.get("loop_cpu", float("nan"))
                print(f"\n{s.name} with {label}: {len(t)} solves")
                print(f"  solve time, whole run  {describe(ms)}   (target median <= "
                      f"{TARGET_MEDIAN_MS.get(solver, float('nan')):g} ms)")
                print(f"  solve time, mission    {describe(ms[mission])}")
                print(f"  iterations median {np.median(st['iterations']):.0f}, max {st['iterations'].max():.0f}; "
                      f"fallbacks {st['fallbacks'][-1]:.0f} (statuses "
                      f"{dict(zip(*np.unique(st['status'], return_counts=True)))})")
                print(f"  run: loop {wall['loop']:.1f} s wall, {wall.get('loop_cpu', float('nan')):.1f} s CPU; "
                      f"whole run {whole:.1f} s; real-time factor {simulated / wall['loop']:.1f}x (loop), "
                      f"{simulated / whole:.1f}x (whole run), target >= {RTF_TARGET.get(solver, float('nan')):g}x")
                print(f"  NMPC FMU {wall['fmus'][instance]:.1f} s of the loop "
                      f"({100 * wall['fmus'][instance] / wall['loop']:.0f} %); solves {ms.sum() / 1e3:.1f} s; "
                      "other FMUs " + ", ".join(f"{n} {v:.1f} s" for n, v in wall["fmus"].items() if n != instance)
                      + f"; master {wall.get('master', float('nan')):.1f} s")
                for dof in ("surge", "heave", "pitch"):
                    if dof in m:
                        print(f"  {dof:5s} RMSE {m[dof]['rmse']:.4f}, max error {m[dof]['max_error']:.4f}")
    for (solver, codegen), cpu in cpus.items():
        if solver != "ipopt" and ("ipopt", codegen) in cpus:
            print(f"\n{solver} against IPOPT ({BACKEND_NAMES[codegen]}): loop CPU {cpus['ipopt', codegen] / cpu:.2f}x "
                  f"faster (target >= {RTI_VS_IPOPT:g}x for rti)")
        if (solver, codegen) in ff_cpus:
            print(f"{solver} ({BACKEND_NAMES[codegen]}) against the FF run before it: loop CPU "
                  f"{cpu / ff_cpus[solver, codegen]:.2f}x the FF's (target <= {RTI_VS_FF:g}x for rti)")
    for solver in solvers:
        if (solver, True) in medians and (solver, False) in medians:
            print(f"\n{solver}: virtual machine / compiled: median solve time "
                  f"{medians[solver, False] / medians[solver, True]:.2f}x, loop wall time "
                  f"{loops[solver, False] / loops[solver, True]:.2f}x")


def inprocess(scenario, solvers, backends) -> None:
    """The same controller settings, in-process against the true sea's own load (module
    docstring), timed by wall clock and thread CPU time per solve."""
    from components.control import nmpc_loop as loop
    from components.reference.square import SquareMission
    from components.waves.field import WaveField

    instance = nmpc_instance(scenario)
    exp = scenario.experiment
    sea = scenario.sea.get("state", "W2")
    field = WaveField(sea_state=sea, wave_seed=int(scenario.sea.get("seed", 1)))
    mission = SquareMission(mission_start=exp.warmup, mission_duration=exp.stop - exp.warmup, horizon=50)
    for solver in solvers:
        for codegen in backends:
            controller = nmpc_model(with_solver(scenario, instance, solver, codegen), instance)
            wall, cpu = [], []
            output = controller.output

            def timed(t, inputs, output=output, wall=wall, cpu=cpu):
                w0, c0 = time.perf_counter(), time.thread_time()
                out = output(t, inputs)
                wall.append(time.perf_counter() - w0)
                cpu.append(time.thread_time() - c0)
                return out
            controller.output = timed
            t0 = time.perf_counter()
            res = loop.run(controller, mission, exp.n_steps, t0=exp.start,
                           disturbance=loop.wave_disturbance(field), preview=loop.wave_preview(field, 51))
            total = time.perf_counter() - t0
            w, c = np.array(wall) * 1e3, np.array(cpu) * 1e3
            print(f"\nin-process {sea} with {solver}, {BACKEND_NAMES[controller.ocp.compiled]} "
                  f"(true-sea preview): {len(w)} solves in {total:.1f} s")
            print(f"  wall clock  {describe(w)}")
            print(f"  thread CPU  {describe(c)}")
            print(f"  fallbacks {res.outputs['stats'][-1, 4]:.0f}; mission RMSE {np.round(res.rmse(exp.warmup), 4)}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "nmpc_W2.toml")
    p.add_argument("--solvers", nargs="+", default=["ipopt", "sqpmethod"])
    p.add_argument("--codegen", nargs="+", choices=sorted(BACKENDS), default=["on", "off"],
                   help="evaluation backends: on (compiled C), off (CasADi's virtual machine)")
    p.add_argument("--inprocess", action="store_true", help="also time the solves in-process")
    p.add_argument("--vs-ff", action="store_true", help="run the scenario's FF twin before each NMPC run")
    p.add_argument("--fmu-dir", type=Path, default=None)
    args = p.parse_args(argv)
    scenario = sc.load(args.scenario)
    cosimulation(scenario, args.solvers, [BACKENDS[b] for b in args.codegen], args.fmu_dir,
                 ff_twin(args.scenario) if args.vs_ff else None)
    if args.inprocess:
        inprocess(scenario, args.solvers, [BACKENDS[b] for b in args.codegen])
    return 0


if __name__ == "__main__":
    sys.exit(main())
