"""The README's first screen stays true: its two commands are what CI runs, and the main job
prints what the README says it prints."""
from __future__ import annotations

import re
import subprocess
import sys

import pytest

from .pages import ROOT, read

README = read(ROOT / "README.md")


def _commands():
    first = README.blocks[0]
    assert first.language == "bash", "the README opens with its two commands"
    return [line for line in first.text.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def test_the_readme_is_a_first_screen():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 150


def test_ci_runs_the_readmes_test_command():
    setup, tests = _commands()
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    test_command = tests.split("&&")[-1].strip()
    assert test_command in [line.strip() for line in ci], f"{test_command!r} is not a line of .ci/run"
    # and in the environment the README's command makes: the same extra, installed from the checkout
    extra = re.search(r'pip install -e "\.\[(\w+)\]"', tests).group(1)
    install = next(line for line in ci if "pip install" in line and " -e " in line)
    assert extra in re.search(r"\.\[([\w,]+)\]", install).group(1).split(",")
    assert setup.split("&&")[-1].strip() == "python -m orchestrator run scenarios/cpd_W1.toml"


def _printed_block():
    """The block that follows "and prints:" in the README."""
    for block in README.blocks[1:]:
        if block.language in ("", "text") and "results in" in block.text:
            return block.text.splitlines()
    raise AssertionError("the README shows what the main job prints")


@pytest.mark.slow
def test_the_main_job_prints_what_the_readme_shows(tmp_path):
    """The main job, run as the README runs it (from the repository's root; results into a
    temporary folder): every line but the wall time's is the README's, digit for digit."""
    out = tmp_path / "cpd_W1"
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "run", "scenarios/cpd_W1.toml",
                           "--out", str(out), "--quiet"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    printed = proc.stdout.splitlines()
    shown = _printed_block()
    timing = re.compile(r"^cpd_W1: 6000 steps in [\d.]+ s \([\d.]+x real time\)$")   # below 10x: two digits
    assert timing.match(printed[0]) and timing.match(shown[0]), (printed[0], shown[0])
    assert printed[1:-1] == shown[1:-1]
    assert printed[-1] == f"results in {out}" and shown[-1] == "results in results/cpd_W1"
