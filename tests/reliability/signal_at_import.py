"""``python signal_at_import.py MODULE SIGNUM ARGS...``: ``python -m orchestrator ARGS``
with ``SIGNUM`` sent to this process at the moment ``MODULE`` is first imported (a signal at
a known point of the command line's life, for tests/reliability/test_signals.py)."""
import importlib.abc
import os
import runpy
import sys


class SignalAtImport(importlib.abc.MetaPathFinder):
    def __init__(self, module: str, signum: int):
        self.module, self.signum = module, signum

    def find_spec(self, name, path=None, target=None):
        if name == self.module:
            sys.meta_path.remove(self)
            os.kill(os.getpid(), self.signum)
        return None                     # the normal finders import it


if __name__ == "__main__":
    module, signum = sys.argv[1], int(sys.argv[2])
    sys.argv = ["orchestrator"] + sys.argv[3:]
    sys.path.insert(0, os.getcwd())
    sys.meta_path.insert(0, SignalAtImport(module, signum))
    runpy.run_module("orchestrator", run_name="__main__", alter_sys=True)
