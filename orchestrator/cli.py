"""Command line of the master::

    python -m orchestrator run SCENARIO [--out DIR] [--quiet] [--algorithm jacobi] [--fmu-dir DIR]
    python -m orchestrator run FILE.ssp [...]        (an SSP archive: see orchestrator.ssp)
    python -m orchestrator export SCENARIO --ssp FILE.ssp [--fmu-dir DIR] [--quiet]
    python -m orchestrator run STUDY [--out DIR] [--quiet] [--fmu-dir DIR]   (a file with [study]:
                                      see orchestrator.study; more options: python -m orchestrator.study)
    python -m orchestrator list [--scenarios DIR]
    python -m orchestrator describe FMU [--all] [--fmu-dir DIR]
    python -m orchestrator build [NAMES ...] [--fmu-dir DIR]

Exit status: 0 on success, 1 when a run failed while stepping (an FMU error; the results up
to the failure are written; also a full disk), 2 for a scenario error, an unreadable input
file, a results folder that cannot take the run, an FMU refusing its parameters at
initialisation (nothing was simulated) or bad usage, 130 when
interrupted by SIGINT (Ctrl-C) and 143 by SIGTERM (the run stops between two steps; the
results up to then are written). docs/reliability.md lists every case.
"""
from __future__ import annotations

import argparse
import shutil
import signal
import sys
import tempfile
import tomllib
from pathlib import Path
from typing import List, Optional

from .scenario import ALGORITHMS, ScenarioError


def _scenario_dir(given: Optional[Path]) -> Path:
    if given is not None:
        return given
    local = Path("scenarios")
    if local.is_dir():
        return local
    from components.fmi import build

    return build.PACKAGE_DIR.parent / "scenarios"


def cmd_run(args) -> int:
    from . import study

    if args.scenario.suffix.lower() == ".ssp":   # an SSP archive, extracted for the run
        from .signals import at_abort, discard

        with tempfile.TemporaryDirectory(prefix="wave_nmpc_ssp_") as workdir:
            cleanup = at_abort(lambda: shutil.rmtree(workdir, ignore_errors=True))
            try:
                return _run(args, workdir)
            finally:
                discard(cleanup)
    if study.is_study(args.scenario):   # a study file ([study] table): the whole matrix
        return study.cli_run(args.scenario, out=args.out, quiet=args.quiet, fmu_dir=args.fmu_dir,
                             algorithm=args.algorithm)
    return _run(args)


def _run(args, ssp_workdir: Optional[str] = None) -> int:
    from .run import run

    try:
        scenario = args.scenario
        if ssp_workdir is not None:
            from . import ssp

            scenario = ssp.load(args.scenario, ssp_workdir)
        outcome = run(scenario, out_dir=args.out, algorithm=args.algorithm, quiet=args.quiet,
                      fmu_dir=args.fmu_dir, log=lambda m: print(m, file=sys.stderr))
    except ScenarioError as exc:
        message = str(exc)
        if ssp_workdir is not None and not message.startswith(str(args.scenario)):
            # found when checking the system against the FMUs: "connection 3" is the third
            # ssd:Connection, "fmus.waves" the component waves
            message = f"{args.scenario}: SystemStructure.ssd: {message}"
        print(f"error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:   # before the run started (orchestrator.signals)
        sig = getattr(exc, "signal", 2)
        print(f"interrupted by {signal.Signals(sig).name} before the run started; nothing was simulated",
              file=sys.stderr)
        return 128 + sig
    result = outcome.result
    wall = result.wall
    for text in outcome.warnings:
        print(f"warning: {text}", file=sys.stderr)
    if result.status == "interrupted":
        print(f"{result.message}; the results up to then are written", file=sys.stderr)
    elif result.signal:
        print(f"{signal.Signals(result.signal).name} arrived after the last step: the run is complete",
              file=sys.stderr)
    elif outcome.ok:
        m = outcome.summary.get("metrics") or {}
        print(f"{outcome.summary['name']}: {result.steps} steps in {wall['total']:.2f} s "
              f"({outcome.summary['real_time_factor']:.0f}x real time)")
        for dof in ("surge", "heave", "pitch"):
            if dof in m:
                extra = f" ({m[dof]['rmse_deg']:.3g} deg)" if dof == "pitch" else ""
                print(f"  {dof:5s} RMSE {m[dof]['rmse']:.4g}{extra}, max error {m[dof]['max_error']:.4g}")
        if "power" in m:
            print(f"  power mean {m['power']['mean_W']:.1f} W, energy {m['power']['energy_J']:.0f} J")
        if "solver" in m and "solve_time" in m["solver"]:
            st = m["solver"]["solve_time"]
            fallbacks = m["solver"].get("fallbacks", {}).get("last", 0)
            print(f"  solver: median {1e3 * st['median']:.2f} ms, p95 {1e3 * st['p95']:.2f} ms, "
                  f"max {1e3 * st['max']:.1f} ms per step; {fallbacks:.0f} fallbacks")
        lost = m.get("loss_of_control") or {}
        if lost.get("lost_control"):
            print(f"  LOST CONTROL at t = {lost.get('time')} s ({lost.get('reason')})")
    else:
        print(f"run failed: {result.message}", file=sys.stderr)
    print(f"results in {outcome.out_dir}")
    return outcome.exit_code


def cmd_export(args) -> int:
    from . import ssp, study

    if study.is_study(args.scenario):
        print(f"error: {args.scenario} is a study file ([study]); export one scenario file",
              file=sys.stderr)
        return 2
    try:
        system = ssp.export(args.scenario, args.ssp, fmu_dir=args.fmu_dir,
                            log=None if args.quiet else (lambda m: print(m, file=sys.stderr)))
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    n_params = sum(len(i.parameters) for i in system.instances.values())
    print(f"{args.ssp}: {len(system.instances)} components, {len(system.links)} connections, "
          f"{n_params} parameter values")
    return 0


def cmd_list(args) -> int:
    from components.fmi import build

    folder = _scenario_dir(args.scenarios)
    print(f"scenarios in {folder}:")
    files = sorted(folder.glob("*.toml")) if folder.is_dir() else []
    if not files:
        print("  (none)")
    for f in files:
        try:
            data = tomllib.loads(f.read_text())
            desc = data.get("description", "")
        except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError) as exc:
            desc = f"(unreadable: {exc})"
        print(f"  {f.stem:20s} {desc}")
    print("FMUs that can be built:")
    for name, src in build.discover().items():
        print(f"  {name:20s} {src.script.relative_to(build.PACKAGE_DIR.parent)}")
    return 0


def cmd_describe(args) -> int:
    from .system import SystemError_, read_instance, resolve_fmu

    try:
        path = resolve_fmu(args.fmu, "describe", Path.cwd(), args.fmu_dir,
                           log=lambda m: print(m, file=sys.stderr))
        inst = read_instance("describe", args.fmu, path)
    except SystemError_ as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from .describe import lines

    for line in lines(inst, path, all_scalars=args.all):
        print(line)
    return 0


def cmd_build(args) -> int:
    from components.fmi import build

    known = build.discover()
    names = args.names or sorted(known)
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"error: unknown FMU(s) {unknown}; known: {sorted(known)}", file=sys.stderr)
        return 2
    for name, path in build.ensure_built(names, args.fmu_dir).items():
        print(f"{name:12s} {path}")
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m orchestrator", description="FMI co-simulation master")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="co-simulate a scenario")
    r.add_argument("scenario", type=Path, help="scenario TOML file, study file or .ssp archive")
    r.add_argument("--out", type=Path, default=None, help="results folder (default results/<name>/)")
    r.add_argument("--quiet", action="store_true", help="no progress bar, no build messages")
    r.add_argument("--algorithm", choices=ALGORITHMS, default=None, help="override the scenario's master algorithm")
    r.add_argument("--fmu-dir", type=Path, default=None, help="where FMUs are built (default fmus/)")
    r.set_defaults(func=cmd_run)
    e = sub.add_parser("export", help="write a scenario as an SSP 1.0 archive (FMUs, system, parameters)")
    e.add_argument("scenario", type=Path, help="scenario TOML file")
    e.add_argument("--ssp", type=Path, required=True, help="the .ssp file to write")
    e.add_argument("--quiet", action="store_true", help="no build messages")
    e.add_argument("--fmu-dir", type=Path, default=None, help="where FMUs are built (default fmus/)")
    e.set_defaults(func=cmd_export)
    ls = sub.add_parser("list", help="list the scenarios and the FMUs that can be built")
    ls.add_argument("--scenarios", type=Path, default=None, help="scenario folder (default scenarios/)")
    ls.set_defaults(func=cmd_list)
    d = sub.add_parser("describe", help="show an FMU's variables (builds it if needed)")
    d.add_argument("fmu", help="model identifier or path to a .fmu file")
    d.add_argument("--all", action="store_true", help="every scalar on its own line (default: a family on one line)")
    d.add_argument("--fmu-dir", type=Path, default=None)
    d.set_defaults(func=cmd_describe)
    b = sub.add_parser("build", help="build FMUs that are missing or stale (default: all)")
    b.add_argument("names", nargs="*")
    b.add_argument("--fmu-dir", type=Path, default=None)
    b.set_defaults(func=cmd_build)
    return p


def main(argv: Optional[List[str]] = None) -> int:
    args = parser().parse_args(argv)
    return args.func(args)
