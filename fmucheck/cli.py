"""The command line of ``python -m fmus check`` (also ``python -m fmucheck``)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import List, Optional

from .checks import (CHECKS, DEFAULT_TIMEOUT, DEFAULT_TOLERANCE, FAIL, GROUNDS, POLICY_CHECKS, Result, Settings,
                     check_fmu, counted, results_json)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m fmus check",
        description="Check FMI 2.0 co-simulation FMUs, each check in child processes. Prints PASS, FAIL "
                    "or SKIP and one line of evidence per check; the exit code is the number of failures "
                    "(at most 250), 255 for a usage error.",
        epilog="checks: " + "; ".join(f"{k}: {v[1]} [{GROUNDS[k]}]" for k, v in CHECKS.items()))
    p.add_argument("fmus", nargs="*", type=Path, metavar="PATH.fmu", help="the FMU(s) to check")
    p.add_argument("--all", action="store_true", help="check every built FMU of the project (fmus/*.fmu)")
    p.add_argument("--inputs", type=Path, metavar="FILE",
                   help="input signals, a CSV as for FMPy (a 'time' column, then one column per input); "
                        "default: inputs held at their start values")
    p.add_argument("--stop", type=float, metavar="T", help="stop time (default: the DefaultExperiment's)")
    p.add_argument("--json", type=Path, metavar="FILE", help="write all results to FILE")
    p.add_argument("--repeat", type=int, default=5, metavar="N",
                   help="runs of each exit check (default: %(default)s)")
    p.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE, metavar="X",
                   help="relative tolerance |a - b| <= X (1 + |b|) of one step vs two half steps and of the "
                        "initialisation outputs (default: %(default)g)")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, metavar="S",
                   help="seconds before a child process counts as hung (default: %(default)g)")
    p.add_argument("--checks", metavar="NAMES", help="comma-separated subset of the checks")
    p.add_argument("--strict", action="store_true",
                   help=f"count the policy checks' failures too ({', '.join(POLICY_CHECKS)}: this project's "
                        f"policy, not FMI 2.0's)")
    return p


# Exit codes: the number of failures, at most MAX_FAILURES; a usage error is USAGE, which no
# failure count gives.
MAX_FAILURES = 250
USAGE = 255


def _line(r: Result, strict: bool = False) -> str:
    policy = r.check in POLICY_CHECKS
    mark = " [policy, not counted: --strict counts it]" if policy and r.status == FAIL and not strict else ""
    return f"{r.status}  {r.check:<18s} {r.evidence}{mark}"


def main(argv: Optional[List[str]] = None, fmu_dir: Optional[Path] = None) -> int:
    """Check the FMUs ``argv`` names; ``fmu_dir`` is the folder ``--all`` checks (default
    ``./fmus``). Returns the number of failures (at most :data:`MAX_FAILURES`), or
    :data:`USAGE` for a usage error."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:      # -h (0) or a usage error (argparse's 2)
        return 0 if exc.code == 0 else USAGE
    try:
        return _run(args, fmu_dir)
    except _UsageError as exc:
        parser.print_usage(sys.stderr)
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return USAGE


class _UsageError(Exception):
    pass


def _run(args, fmu_dir: Optional[Path]) -> int:
    paths: List[Path] = list(args.fmus)
    if args.all:
        folder = Path(fmu_dir) if fmu_dir is not None else Path.cwd() / "fmus"
        built = sorted(folder.glob("*.fmu"))
        if not built:
            raise _UsageError(f"no FMU in {folder}: build them first (python -m fmus build)")
        paths += built
    if not paths:
        raise _UsageError("give an FMU or --all")
    if args.inputs is not None and len(paths) > 1:
        raise _UsageError("--inputs applies to one FMU")
    only = None
    if args.checks:
        only = [c.strip() for c in args.checks.split(",") if c.strip()]
        unknown = [c for c in only if c not in CHECKS]
        if unknown:
            raise _UsageError(f"unknown check(s) {unknown}; known: {', '.join(CHECKS)}")
    if args.repeat < 1:
        raise _UsageError("--repeat must be at least 1")
    settings = Settings(stop=args.stop, inputs=args.inputs.resolve() if args.inputs else None,
                        repeat=args.repeat, tolerance=args.tolerance, timeout=args.timeout)
    if settings.inputs is not None:
        err = _check_inputs(paths[0], settings.inputs)
        if err:
            raise _UsageError(err)

    reports = []
    table = {}
    failures = 0
    for path in paths:
        print(f"{path}", flush=True)
        try:
            ctx, results = check_fmu(path, settings, only,
                                     report=lambda r: print("  " + _line(r, args.strict), flush=True))
        except (ValueError, OSError) as e:
            print(f"  cannot check: {e}", flush=True)
            failures += 1
            reports.append({"fmu": str(path), "error": str(e), "failures": 1})
            continue
        n_fail = counted(results, args.strict)
        failures += n_fail
        policy = sum(r.status == FAIL for r in results) - n_fail
        apart = f"; {policy} policy check{'s' if policy > 1 else ''} failed, not counted" if policy else ""
        print(f"  {n_fail} of {len(results)} checks failed{apart} ({ctx.experiment})", flush=True)
        reports.append(results_json(ctx, results, args.strict))
        table[ctx.cs.modelIdentifier] = {r.check: r.status for r in results}
    if len(paths) > 1 and table:
        print()
        print(summary_table(table))
    if args.json:
        doc = reports[0] if len(reports) == 1 and not args.all else {"fmus": reports, "failures": failures}
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
    return min(failures, MAX_FAILURES)


def summary_table(table) -> str:
    """Checks down, FMUs across."""
    names = list(table)
    checks = [c for c in CHECKS if any(c in row for row in table.values())]
    width = max([len(n) for n in names] + [4])
    lines = [f"{'':18s} " + " ".join(f"{n:>{width}s}" for n in names)]
    for c in checks:
        lines.append(f"{c:18s} " + " ".join(f"{table[n].get(c, '-'):>{width}s}" for n in names))
    lines.append(f"{'failures':18s} " + " ".join(
        f"{sum(s == FAIL for s in table[n].values()):>{width}d}" for n in names))
    return "\n".join(lines)


def _check_inputs(fmu: Path, csv: Path) -> Optional[str]:
    """A usage error in the inputs file (missing, no time column, unknown inputs), else None."""
    from fmpy import read_model_description
    from fmpy.util import read_csv
    if not csv.is_file():
        return f"no such inputs file: {csv}"
    try:
        signals = read_csv(str(csv))
    except Exception as e:  # noqa: BLE001 - any parse error is a usage error
        return f"cannot read {csv}: {e}"
    md = read_model_description(str(fmu), validate=False)
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    cols = list(signals.dtype.names)
    unknown = [c for c in cols[1:] if c not in inputs]
    if unknown:
        return f"{csv}: {unknown} are not inputs of {fmu.name}"
    return None


if __name__ == "__main__":
    sys.exit(main())
