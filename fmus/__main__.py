import sys

from components.fmi.build import main
from orchestrator.pipes import run_main

sys.exit(run_main(main))
