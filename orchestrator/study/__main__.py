import sys

from ..signals import run_command


def _load():
    from .command import main

    return main


sys.exit(run_command(_load))
