"""``python -m orchestrator.report FOLDER``: write the report of a study folder; the report
itself is :mod:`orchestrator.study.report` (this name is kept for the documented command)."""
import sys

from .study.report import main, write_report  # noqa: F401

if __name__ == "__main__":
    from .pipes import run_main

    sys.exit(run_main(main))
