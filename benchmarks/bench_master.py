"""Speed of the co-simulation master on the C-PD scenario (not a test).

Runs the scenario (default ``scenarios/cpd_W1.toml``, 600 s) alternately as an FMU
co-simulation (:mod:`orchestrator.run`) and as the same models in the plain in-process loop
(:mod:`orchestrator.inprocess`), and reports medians over the repeats of

* the wall time of the stepping loop and of the whole run (instantiation, initialisation and
  writing the results included for the co-simulation, model construction for the loop);
* the real-time factor, simulated time / wall time;
* the master overhead, co-simulation wall time / in-process wall time (loop and whole run),
  and the same ratio in process CPU time (which other load on the machine disturbs less);
* the time per FMU (inside its FMI calls) against the time of the same model in-process.

Targets on the reference machine: overhead at most 1.15 on CPU time (issue 14), at least 100x
faster than real time.

    python benchmarks/bench_master.py [SCENARIO] [--repeats 5] [--fmu-dir DIR]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator import scenario as sc  # noqa: E402
from orchestrator.inprocess import InProcessLoop  # noqa: E402
from orchestrator.run import run  # noqa: E402

OVERHEAD_TARGET = 1.15   # issue 14, on CPU time
RTF_TARGET = 100.0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "cpd_W1.toml")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--fmu-dir", type=Path, default=None)
    args = p.parse_args(argv)

    scenario = sc.load(args.scenario)
    simulated = scenario.experiment.stop - scenario.experiment.start
    co_loop, co_total, in_loop, in_total, co_cpu, in_cpu = [], [], [], [], [], []
    fmu_times, model_times = [], []
    with tempfile.TemporaryDirectory(prefix="bench_master_") as tmp:
        run(scenario, out_dir=Path(tmp) / "warm", fmu_dir=args.fmu_dir, figures=False)  # build, load, cache
        for r in range(args.repeats):
            out = run(scenario, out_dir=Path(tmp) / f"co{r}", fmu_dir=args.fmu_dir, figures=False)
            if not out.ok:
                print(f"co-simulation failed: {out.result.message}")
                return 1
            co_loop.append(out.result.wall["loop"])
            co_cpu.append(out.result.wall["loop_cpu"])
            co_total.append(out.result.wall["total"])
            fmu_times.append(out.result.wall["fmus"])

            t0 = time.perf_counter()
            loop = InProcessLoop(scenario)
            res = loop.run()
            in_total.append(time.perf_counter() - t0)
            in_loop.append(res.wall)
            in_cpu.append(res.cpu)
            model_times.append(res.model_seconds)
            print(f"repeat {r + 1}/{args.repeats}: co-simulation loop {co_loop[-1]:.3f} s, "
                  f"in-process loop {in_loop[-1]:.3f} s")

    med = statistics.median
    print(f"\nscenario {scenario.name}: {scenario.experiment.n_steps} steps, {simulated:g} s simulated, "
          f"medians of {args.repeats} interleaved repeats")
    print(f"  co-simulation  loop {med(co_loop):7.3f} s   whole run {med(co_total):7.3f} s   "
          f"real-time factor {simulated / med(co_loop):6.1f}x (loop), {simulated / med(co_total):6.1f}x (run)")
    print(f"  in-process     loop {med(in_loop):7.3f} s   whole run {med(in_total):7.3f} s   "
          f"real-time factor {simulated / med(in_loop):6.1f}x (loop)")
    ratio_loop = med(co_loop) / med(in_loop)
    ratio_total = med(co_total) / med(in_total)
    print(f"  master overhead: {ratio_loop:.3f} (loop), {ratio_total:.3f} (whole run)   target <= {OVERHEAD_TARGET} (CPU)")
    print(f"  same in process CPU time (less sensitive to other load on the machine): "
          f"{med(co_cpu) / med(in_cpu):.3f} (loop: {med(co_cpu):.3f} s / {med(in_cpu):.3f} s)")
    print(f"  per-step cost: co-simulation {1e3 * med(co_loop) / scenario.experiment.n_steps:.3f} ms, "
          f"in-process {1e3 * med(in_loop) / scenario.experiment.n_steps:.3f} ms")
    print("\n  time per FMU (median s): inside FMI calls vs the same model in-process")
    for name in fmu_times[0]:
        f = med(t[name] for t in fmu_times)
        m = med(t.get(name, float("nan")) for t in model_times)
        print(f"    {name:12s} {f:7.3f}   {m:7.3f}   ratio {f / m:5.2f}")
    master = med(c - sum(t.values()) for c, t in zip(co_loop, fmu_times))
    print(f"    {'master':12s} {master:7.3f}   (exchange, recording, observers)")
    rtf, rtf_best, rtf_cpu = simulated / med(co_loop), simulated / min(co_loop), simulated / med(co_cpu)
    print(f"\n  real-time factor of the co-simulation loop: x{rtf:.0f} (median wall), x{rtf_best:.0f} "
          f"(fastest repeat), x{rtf_cpu:.0f} (CPU time)")
    ratio_cpu = med(co_cpu) / med(in_cpu)
    verdict = lambda ok: "met" if ok else "NOT met"  # noqa: E731
    print(f"  overhead target (<= {OVERHEAD_TARGET}): {verdict(ratio_loop <= OVERHEAD_TARGET)} on wall time "
          f"({ratio_loop:.2f}), {verdict(ratio_cpu <= OVERHEAD_TARGET)} on CPU time ({ratio_cpu:.2f})")
    print(f"  real-time target (x{RTF_TARGET:.0f}): {verdict(rtf >= RTF_TARGET)} on the median wall time, "
          f"{verdict(rtf_cpu >= RTF_TARGET)} on CPU time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
