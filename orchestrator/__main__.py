import sys

from .cli import main
from .pipes import run_main

# A normal exit: the FMUs' own teardown (components/fmi/teardown.py) makes it safe, and the
# FMU extraction folders are removed on the way out. A closed output pipe ends quietly.
sys.exit(run_main(main))
