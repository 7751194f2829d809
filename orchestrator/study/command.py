"""``python -m orchestrator.study STUDY [options]``: run a study file on Dask (a local
cluster, or ``--scheduler ADDRESS``) and write its report. Exit status: 0 every run ok,
1 some run not ok, 2 a bad study file or option, 128 + the signal when stopped (SIGINT,
SIGTERM: study.json records every run, ``--reuse`` resumes)."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import List, Optional

from ..paths import scenario_file
from .execution import run_study
from .planning import StudyInterrupted, load, select


def cli_run(path, out=None, quiet=False, fmu_dir=None, algorithm=None, controllers=None, cases=None,
            seeds=None, workers=None, reuse=False, experiment=None, scheduler=None, overrides=None) -> int:
    """Run a study file from the command line; exit status as :mod:`orchestrator.cli`
    (SIGTERM stops the study as Ctrl-C does, exit 143)."""
    import signal
    import threading

    log = lambda m: print(m, file=sys.stderr)   # noqa: E731
    received: List[int] = []

    def on_term(signum, frame):
        received.append(signum)
        raise StudyInterrupted("study interrupted", signum)

    main = threading.current_thread() is threading.main_thread()
    # SIGINT explicitly too: a study started in the background of a script inherits SIGINT
    # ignored, and `kill -INT` must still stop it as Ctrl-C does (as a single run's master).
    previous = ({s: signal.signal(s, h) for s, h in ((signal.SIGTERM, on_term),
                                                    (signal.SIGINT, signal.default_int_handler))}
                if main else {})
    try:
        return _cli_run(path, out, quiet, fmu_dir, algorithm, controllers, cases, seeds, workers, reuse,
                        experiment, log, received, scheduler, overrides)
    finally:
        for s, old in previous.items():
            signal.signal(s, old if old is not None else signal.SIG_DFL)


def _cli_run(path, out, quiet, fmu_dir, algorithm, controllers, cases, seeds, workers, reuse, experiment,
             log, received, scheduler=None, overrides=None) -> int:
    import signal

    from ..signals import check

    try:
        check()                 # a signal while the command started: no study is begun
        study = select(load(path), controllers=controllers, cases=cases, seeds=seeds, workers=workers,
                       experiment=experiment, scheduler=scheduler, overrides=overrides)
        outcome = run_study(study, out_dir=out, fmu_dir=fmu_dir, reuse=reuse, quiet=quiet,
                            algorithm=algorithm, log=log)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        sig = getattr(exc, "signal", None) or (received[0] if received else signal.SIGINT)
        print(f"interrupted by {signal.Signals(sig).name}: no further run started; study.json records "
              f"every run's status (--reuse resumes)", file=sys.stderr)
        return 128 + sig
    bad = [r for r in outcome.runs if r["status"] not in ("ok", "reused")]
    print(f"{study.name}: {len(outcome.runs)} runs in {outcome.wall_s:.0f} s wall "
          f"({len(bad)} not ok); report in {outcome.out_dir / 'report.md'}")
    for r in bad:
        print(f"  {r['key']}: {r['status']}: {r['message']}", file=sys.stderr)
    return 0 if not bad else 1


def _csv(text: Optional[str]) -> Optional[List[str]]:
    return None if text is None else [s.strip() for s in text.split(",") if s.strip()]


def main(argv: Optional[List[str]] = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m orchestrator.study",
                                description="Run a study file (orchestrator.study.planning) on Dask.")
    p.add_argument("study", type=scenario_file, help="study file (or the name of one of the package's studies)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default results/<name>/)")
    p.add_argument("--controllers", default=None, help="comma-separated subset of the study's controllers")
    p.add_argument("--cases", default=None, help="comma-separated subset of the study's cases")
    p.add_argument("--seeds", type=int, default=None, help="number of seeds M")
    p.add_argument("--workers", type=int, default=None,
                   help="local Dask worker processes (default: the study's, else the number of cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="submit to this running Dask scheduler (e.g. tcp://10.0.0.5:8786) instead of a local cluster")
    p.add_argument("--stop", type=float, default=None, help="override experiment.stop (s)")
    p.add_argument("--warmup", type=float, default=None, help="override experiment.warmup (s)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set a scenario key in every run, e.g. mission.depth=12 (repeatable; checked as in the "
                        "scenario files; recorded in study.json; not the keys the study sets: sea.state, the seeds)")
    p.add_argument("--reuse", action="store_true", help="keep runs already done with the same scenario and FMUs")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--fmu-dir", type=Path, default=None)
    a = p.parse_args(argv)
    experiment = {k: v for k, v in (("stop", a.stop), ("warmup", a.warmup)) if v is not None}
    return cli_run(a.study, out=a.out, quiet=a.quiet, fmu_dir=a.fmu_dir, controllers=_csv(a.controllers),
                   cases=_csv(a.cases), seeds=a.seeds, workers=a.workers, reuse=a.reuse, experiment=experiment,
                   scheduler=a.scheduler, overrides=a.set)


if __name__ == "__main__":
    sys.exit(main())
