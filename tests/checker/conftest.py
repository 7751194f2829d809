"""The checker's test FMUs, built once per session, and the checker's verdicts on them (one
``python -m fmus check`` per variant, made once when a test first asks for it)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Dict, Tuple

import pytest

from .variants import VARIANTS, build_variant

ROOT = Path(__file__).resolve().parents[2]
REPEAT = "2"  # runs of each exit check: small, the exit defect here crashes every run


def run_check(*args, cwd: Path = ROOT, env=None, timeout: float = 600) -> subprocess.CompletedProcess:
    """``python -m fmus check ARGS`` from the checkout, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "fmus", "check", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="session")
def variant_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("checker_fmus")


@pytest.fixture(scope="session")
def variant_fmu(variant_dir):
    built: Dict[str, Path] = {}

    def get(defect: str) -> Path:
        if defect not in built:
            built[defect] = build_variant(defect, variant_dir)
        return built[defect]
    return get


@pytest.fixture(scope="session")
def verdict(variant_fmu, variant_dir):
    """defect -> (exit code, the --json document, stdout) of a full check of that variant."""
    done: Dict[str, Tuple[int, dict, str]] = {}

    def get(defect: str):
        if defect not in done:
            out = variant_dir / f"{defect}.json"
            proc = run_check(variant_fmu(defect), "--repeat", REPEAT, "--json", out)
            assert out.exists(), proc.stdout + proc.stderr
            done[defect] = (proc.returncode, json.loads(out.read_text()), proc.stdout)
        return done[defect]
    return get


def statuses(doc: dict) -> Dict[str, str]:
    return {r["check"]: r["status"] for r in doc["results"]}
