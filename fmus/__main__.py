"""Build output folder for the component FMUs (``python -m fmus build``); the .fmu files are
built from components/ and not committed. ``python -m fmus check`` is the checker's
(the fmucheck package), handed over here so that the build and the checker stay apart."""
import sys

from components.fmi.build import default_fmu_dir, main
from orchestrator.pipes import run_main

if sys.argv[1:2] == ["check"]:
    from fmucheck import main as check

    sys.exit(run_main(lambda: check(sys.argv[2:], fmu_dir=default_fmu_dir())))
sys.exit(run_main(main))
