"""Where the time of a closed-loop run goes, per FMU and per FMI call (not a test).

Runs each scenario once through the co-simulation master (:mod:`orchestrator.run`, recording
and metrics on, as a user runs it) and prints one table per run:

* per FMU instance: the time inside its ``fmi2SetReal``, ``fmi2GetReal`` and ``fmi2DoStep``
  calls over the stepping loop (``RunResult.wall["fmu_calls"]``), in ms per step, and its
  share of the loop. A feedthrough model computes its outputs on the first ``fmi2GetReal``
  after its inputs change, so the NMPC's solve and the DSWP's prediction sit in "get";
* "master": the rest of the loop (the exchange between FMUs, recording, the observers);
* for an NMPC instance that reports its solve times (``stats.solve_time``, in
  ``walltime.csv``): the solver's own time and the controller's time outside it, per step;
* with ``--inprocess`` (C-PD loops only): the same models stepped in the plain in-process
  loop (:mod:`orchestrator.inprocess`), per model, and the FMI side's ratio against it;
* with ``--cprofile N``: the N functions with the most own time over the run (the FMUs'
  Python runs in this interpreter, so their functions appear too, under the FMU's
  extraction folder).

The first run of a configuration compiles the NMPC's problem (a disk cache): run once
before measuring. One run each, so the figures carry the machine's load of the moment.

    python benchmarks/profile.py [SCENARIO ...] [--param INSTANCE.NAME=VALUE ...]
                                 [--inprocess] [--cprofile N] [--fmu-dir DIR] [--out DIR]

Default: ``scenarios/nmpc_W1.toml`` and ``scenarios/cpd_W1.toml``.
"""
from __future__ import annotations

import sys
from pathlib import Path

# This file's folder comes first on sys.path when it runs as a script, and its name would
# shadow the standard library's ``profile``, which cProfile imports.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import argparse  # noqa: E402
import cProfile  # noqa: E402
import csv  # noqa: E402
import dataclasses  # noqa: E402
import io  # noqa: E402
import pstats  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator import scenario as sc  # noqa: E402
from orchestrator.run import run  # noqa: E402

CALLS = ("set_real", "get_real", "do_step")


def with_parameters(scenario, assignments):
    """The scenario with ``INSTANCE.NAME=VALUE`` parameter overrides (VALUE as TOML: 1, 0.5,
    true, "sqpmethod" or a bare word as a string)."""
    import tomllib

    fmus = dict(scenario.fmus)
    for text in assignments:
        target, sep, raw = text.partition("=")
        instance, dot, name = target.partition(".")
        if not sep or not dot or instance not in fmus:
            raise SystemExit(f"--param {text!r}: expected INSTANCE.NAME=VALUE with INSTANCE one of "
                             f"{sorted(fmus)}")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        spec = fmus[instance]
        fmus[instance] = dataclasses.replace(spec, parameters={**spec.parameters, name: value})
    return dataclasses.replace(scenario, fmus=fmus)


def solve_times(out_dir: Path):
    """{column: [seconds per step]} of the solve times an NMPC reported (walltime.csv)."""
    path = out_dir / "walltime.csv"
    if not path.exists():
        return {}
    with path.open() as f:
        rows = list(csv.reader(f))
    header, data = rows[0], rows[1:]
    return {name: [float(r[i]) for r in data] for i, name in enumerate(header)
            if name.endswith(".stats.solve_time")}


def table(scenario, outcome, out_dir: Path, inprocess=None) -> str:
    wall = outcome.result.wall
    steps = max(1, outcome.result.steps)
    loop = wall["loop"]
    ms = 1e3 / steps
    lines = [f"{scenario.name}: {outcome.result.steps} steps, loop {loop:.2f} s "
             f"({(scenario.experiment.stop - scenario.experiment.start) / loop:.1f}x real time), "
             f"CPU {wall['loop_cpu']:.2f} s, initialisation {wall['initialisation']:.2f} s, "
             f"whole run {wall['total']:.2f} s",
             f"  {'instance':<12} {'set ms':>8} {'get ms':>8} {'step ms':>8} {'total ms':>9} {'share':>6}"
             + ("   in-process ms   FMI / model" if inprocess else "")]
    for name, calls in wall["fmu_calls"].items():
        total = sum(calls.values())
        row = (f"  {name:<12} " + " ".join(f"{calls[c] * ms:8.3f}" for c in CALLS)
               + f" {total * ms:9.3f} {total / loop:6.1%}")
        if inprocess:
            model = inprocess.model_seconds.get(name)
            if model:
                row += f"   {model * ms:13.3f}   {total / model:11.2f}"
        lines.append(row)
    master = wall["master"]
    lines.append(f"  {'master':<12} {'':>8} {'':>8} {'':>8} {master * ms:9.3f} {master / loop:6.1%}"
                 "   (exchange, recording, observers)")
    for column, times in solve_times(out_dir).items():
        instance = column.split(".")[0]
        inside = sum(times)
        outside = wall["fmus"][instance] - inside
        lines.append(f"  {instance}: solver {inside:.2f} s ({1e3 * inside / len(times):.3f} ms per step, "
                     f"median {1e3 * statistics.median(times):.3f} ms), outside the solver "
                     f"{outside:.2f} s = {1e3 * outside / steps:.3f} ms per step")
    if inprocess:
        lines.append(f"  in-process loop {inprocess.wall:.2f} s wall, {inprocess.cpu:.2f} s CPU; master "
                     f"overhead {loop / inprocess.wall:.3f} (wall), {wall['loop_cpu'] / inprocess.cpu:.3f} (CPU)")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenarios", nargs="*", type=Path,
                   default=[ROOT / "scenarios" / "nmpc_W1.toml", ROOT / "scenarios" / "cpd_W1.toml"])
    p.add_argument("--param", action="append", default=[], metavar="INSTANCE.NAME=VALUE")
    p.add_argument("--inprocess", action="store_true", help="also the plain in-process loop (C-PD)")
    p.add_argument("--cprofile", type=int, default=0, metavar="N")
    p.add_argument("--fmu-dir", type=Path, default=None)
    p.add_argument("--out", type=Path, default=None,
                   help="keep each run's results in OUT/<scenario name> (default: a temporary folder)")
    args = p.parse_args(argv)

    for path in args.scenarios:
        scenario = with_parameters(sc.load(path), args.param)
        with tempfile.TemporaryDirectory(prefix="profile_") as tmp:
            out_dir = (args.out or Path(tmp)) / scenario.name
            prof = cProfile.Profile() if args.cprofile else None
            if prof:
                prof.enable()
            outcome = run(scenario, out_dir=out_dir, fmu_dir=args.fmu_dir, figures=False, log=None)
            if prof:
                prof.disable()
            if not outcome.ok:
                print(f"{scenario.name} failed: {outcome.result.message}")
                return 1
            inprocess = None
            if args.inprocess:
                from orchestrator.inprocess import InProcessLoop

                t0 = time.perf_counter()
                inprocess = InProcessLoop(scenario).run()
                inprocess.total = time.perf_counter() - t0
            print(table(scenario, outcome, out_dir, inprocess))
            if prof:
                text = io.StringIO()
                pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(args.cprofile)
                body = text.getvalue()
                print("  " + "\n  ".join(body[body.index("ncalls"):].rstrip().splitlines()))
            print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
