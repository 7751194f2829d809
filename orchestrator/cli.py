"""Command line of the master::

    python -m orchestrator run SCENARIO [--out DIR] [--quiet] [--algorithm jacobi] [--fmu-dir DIR] [--fail-on-loss]
                                      [--set KEY=VALUE ...] [--record VARIABLE ...]   (more columns: orchestrator.plot)
    python -m orchestrator run FILE.ssp [...]        (an SSP archive: see orchestrator.ssp)
    python -m orchestrator export SCENARIO --ssp FILE.ssp [--master jacobi] [--fmu-dir DIR] [--quiet]
    python -m orchestrator run STUDY [--out DIR] [--quiet] [--fmu-dir DIR]   (a file with [study]:
                                      see orchestrator.study; more options: python -m orchestrator.study)
    python -m orchestrator list [--scenarios DIR]
    python -m orchestrator describe FMU [--all] [--fmu-dir DIR]
    python -m orchestrator build [NAMES ...] [--fmu-dir DIR]
    python -m orchestrator plot RUN_DIR [--out DIR]          (a run's figures: orchestrator.plot)
    python -m orchestrator compare RUN_DIR... [--csv FILE] [--figure FILE]   (orchestrator.compare)

Exit status: 0 on success, 1 when a run failed while stepping (an FMU error; the results up
to the failure are written; also a full disk), 2 for a scenario error, an unreadable input
file, a results folder that cannot take the run, an FMU refusing its parameters at
initialisation (nothing was simulated) or bad usage, 3 with ``--fail-on-loss`` when the run
completed but the vehicle breached the surface, tumbled or lost control (the console's last
lines say what happened and when; a run is otherwise 0 then: the loss is a result), 130 when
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

from . import compare, plot
from .paths import package_scenarios, scenario_file
from .scenario import ALGORITHMS, ScenarioError


def _scenario_dir(given: Optional[Path]) -> Path:
    if given is not None:
        return given
    local = Path("scenarios")
    return local if local.is_dir() else package_scenarios()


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
        if getattr(args, "record", None):
            print("error: --record applies to a scenario; a study records what its scenario files list",
                  file=sys.stderr)
            return 2
        return study.cli_run(args.scenario, out=args.out, quiet=args.quiet, fmu_dir=args.fmu_dir,
                             algorithm=args.algorithm, overrides=args.set)
    return _run(args)


def _run(args, ssp_workdir: Optional[str] = None) -> int:
    from . import scenario as scenario_mod
    from .overrides import override
    from .run import run

    try:
        if ssp_workdir is not None:
            from . import ssp

            scenario = ssp.load(args.scenario, ssp_workdir)
        else:
            scenario = scenario_mod.load(args.scenario)
        scenario = override(scenario, args.set)
        if getattr(args, "record", None):
            from .plot import with_record

            scenario = with_record(scenario, args.record)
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
    for text in outcome.summary.get("notes", []):
        if text.startswith("mission:"):          # a run cut before the mission's end
            print(f"note: {text}", file=sys.stderr)
    if result.status == "interrupted":
        print(f"{result.message}; the results up to then are written", file=sys.stderr)
    elif result.signal:
        print(f"{signal.Signals(result.signal).name} arrived after the last step: the run is complete",
              file=sys.stderr)
    elif outcome.ok:
        m = outcome.summary.get("metrics") or {}
        print(_headline(outcome))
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
    if outcome.summary.get("sea"):
        print(f"  sea: {outcome.summary['sea']['line']}")
    for line in _event_lines(outcome):
        print(line)
    lost = _vehicle_lost(outcome.summary)
    print(f"results in {outcome.out_dir}" + (" (summary.json: outcome, events, metrics.loss_of_control)" if lost else ""))
    code = outcome.exit_code
    if code == 0 and getattr(args, "fail_on_loss", False) and lost:
        return LOSS_EXIT
    return code


# --fail-on-loss: the exit status of a completed run in which the vehicle was lost.
LOSS_EXIT = 3


def _vehicle_lost(summary: dict) -> bool:
    """A breach or a tumble (summary ``outcome``), or a loss of control in the mission window
    (``control_lost``, orchestrator.outcome)."""
    return bool(summary.get("control_lost")) or summary.get("outcome") in ("breach", "tumble")


def _headline(outcome) -> str:
    """``name: n steps in s (r x real time)``, or what stopped a run before its first step."""
    result, summary = outcome.result, outcome.summary
    if result.steps == 0 and result.ended:
        return (f"{summary['name']}: stopped at t = {result.ended['time']:.10g} s, before the first step "
                f"({result.ended['kind']}): nothing was simulated")
    rtf = summary["real_time_factor"]
    factor = f"{rtf:.0f}" if rtf >= 10 else f"{rtf:.2g}"
    return (f"{summary['name']}: {result.steps} step{'' if result.steps == 1 else 's'} in "
            f"{result.wall['total']:.2f} s ({factor}x real time)")


def _event_lines(outcome) -> List[str]:
    """What happened to the vehicle (orchestrator.outcome's events), each with its time and
    what it did to the run: the run's last lines before the results folder."""
    summary, result = outcome.summary, outcome.result
    exp = summary.get("experiment", {})
    lines = []
    for e in summary.get("events") or []:
        if e["kind"] == "breach":
            done = (f"{result.steps} of {exp.get('n_steps', '?')} steps" if result.steps else
                    "before its first step")
            lines.append(f"BREACH at t = {e['time']:.10g} s: the vehicle rose above the still-water surface "
                         f"(depth < 0), where the wave and vehicle models end; the run stopped there, {done}")
        elif e["kind"] == "tumble":
            lines.append(f"TUMBLE at t = {e['time']:.10g} s: |pitch| exceeded 90 deg; the run went on to "
                         f"t = {exp.get('start', 0.0) + result.steps * exp.get('step', 0.0):.10g} s")
    return lines


def cmd_export(args) -> int:
    from . import ssp, study

    if study.is_study(args.scenario):
        print(f"error: {args.scenario} is a study file ([study]); export one scenario file",
              file=sys.stderr)
        return 2
    try:
        system = ssp.export(args.scenario, args.ssp, fmu_dir=args.fmu_dir,
                            log=None if args.quiet else (lambda m: print(m, file=sys.stderr)),
                            master=args.master)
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
    r.add_argument("scenario", type=scenario_file,
                   help="scenario TOML file, study file or .ssp archive (or the name of one of the package's scenarios)")
    r.add_argument("--out", type=Path, default=None, help="results folder (default results/<name>/)")
    r.add_argument("--quiet", action="store_true", help="no progress bar, no build messages")
    r.add_argument("--algorithm", choices=ALGORITHMS, default=None, help="override the scenario's master algorithm")
    r.add_argument("--fmu-dir", type=Path, default=None, help="where FMUs are built (default fmus/)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set a scenario key for this run, e.g. mission.depth=12, sea.state=W2, "
                        "fmus.controller.parameters.N=15 (repeatable; checked as in the file; recorded in "
                        "summary.json)")
    r.add_argument("--fail-on-loss", action="store_true",
                   help=f"exit {LOSS_EXIT} when the run completed but the vehicle breached the surface, tumbled or "
                        "lost control (for scripts)")
    plot.add_record_option(r)
    r.set_defaults(func=cmd_run)
    e = sub.add_parser("export", help="write a scenario as an SSP 1.0 archive (FMUs, system, parameters)")
    e.add_argument("scenario", type=scenario_file, help="scenario TOML file (or the name of one of the package's)")
    e.add_argument("--ssp", type=Path, required=True, help="the .ssp file to write")
    e.add_argument("--quiet", action="store_true", help="no build messages")
    e.add_argument("--fmu-dir", type=Path, default=None, help="where FMUs are built (default fmus/)")
    e.add_argument("--master", choices=ALGORITHMS, default=None,
                   help="the master the archive is made for: jacobi (libcosim) sets the controllers' lag "
                        "compensation (lag_steps = 2) and the algorithm; default: the scenario as it is")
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
    plot.add_parser(sub)
    compare.add_parser(sub)
    return p


def main(argv: Optional[List[str]] = None) -> int:
    args = parser().parse_args(argv)
    return args.func(args)
