"""``python -m fmus check``: checks that any FMI 2.0 co-simulation FMU behaves as a host
expects, each check run in child processes so that a crash is a finding.

The checks (``CHECKS``) generalise the project's per-FMU tests (``tests/fmi/contract.py``) to
FMUs the checker knows nothing about: it reads the model description, drives the FMU through
FMPy (``probe.py``) and a plain C host (``children.py``), and compares.
"""
from .checks import CHECKS, FAIL, PASS, SKIP, Result, Settings, check_fmu
from .cli import main

__all__ = ["CHECKS", "FAIL", "PASS", "SKIP", "Result", "Settings", "check_fmu", "main"]
