import sys

from .signals import run_command


def _load():
    from .cli import main
    from .pipes import run_main

    return lambda: run_main(main)


# Signals are deferred from here on (orchestrator/signals.py). A normal exit: the FMUs' own
# teardown (components/fmi/teardown.py) makes it safe, and the FMU extraction folders are
# removed on the way out. A closed output pipe ends quietly.
sys.exit(run_command(_load))
