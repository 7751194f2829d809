import sys

from ..signals import run_command


def _load():
    from ..pipes import run_main
    from .command import main

    return lambda: run_main(main)


sys.exit(run_command(_load))
