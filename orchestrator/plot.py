"""``python -m orchestrator plot RUN_DIR [--out DIR]``: redraw a finished run's figures from
its ``timeseries.csv`` and ``summary.json`` (:mod:`orchestrator.figures`, the same figures
the run command draws), and the run command's ``--record VARIABLE`` that records more than
the scenario file lists (the DSWP's preview rows for 1 and 2 s look-ahead) without changing
the file.

Exit status: 0 when the figures are written, 2 for a folder that is not a finished run's
(no summary.json or no time series; a study folder) or an output folder that cannot be
written.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Sequence, Union

from .scenario import Scenario


def with_record(scenario: Union[Scenario, str, Path], extra: Sequence[str]) -> Scenario:
    """``scenario`` recording ``extra`` as well (``"<instance>.<variable or prefix>"`` each,
    as ``[output] record``); the summary's scenario data says so too. A scenario that
    records every output (no ``record`` list) already has them."""
    from . import scenario as sc

    if not isinstance(scenario, Scenario):
        scenario = sc.load(scenario)
    if scenario.record is None or not extra:
        return scenario
    data = dict(scenario.data)
    output = dict(data.get("output") or {})
    output["record"] = list(scenario.record) + [r for r in extra if r not in scenario.record]
    data["output"] = output
    return sc.parse(data, default_name=scenario.name, base_dir=scenario.base_dir, source=scenario.source)


def cmd_plot(args) -> int:
    from . import figures

    try:
        run = figures.load(args.run_dir)
    except figures.RunFolderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = args.out if args.out is not None else args.run_dir
    try:
        out.mkdir(parents=True, exist_ok=True)
        written, notes = figures.draw(run, out)
    except OSError as exc:
        print(f"error: cannot write the figures in {out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    for path in written:
        print(path)
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("plot", help="redraw a finished run's figures from its results folder")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run's results folder (summary.json, timeseries.csv)")
    p.add_argument("--out", type=Path, default=None, help="where to write the figures (default RUN_DIR)")
    p.set_defaults(func=cmd_plot)


def add_record_option(parser) -> None:
    parser.add_argument("--record", action="append", default=[], metavar="VARIABLE",
                        help='record this variable or prefix too (repeatable), e.g. "dswp.tau_pred[10]" for the '
                             "DSWP's 1 s preview; the scenario file is left as it is")

