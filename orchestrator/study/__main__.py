import sys

from ..pipes import run_main
from .command import main

sys.exit(run_main(main))
