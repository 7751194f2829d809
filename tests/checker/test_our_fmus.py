"""Our eight FMUs pass every behaviour check (``python -m fmus check --all``), run as a user
runs it, in a child process per check."""
import json

import pytest

from components.fmi import build as fmi_build

from .conftest import REPEAT, run_check

pytestmark = pytest.mark.slow   # every check of all eight FMUs: about 110 s of CPU


def test_every_project_fmu_passes_every_check(tmp_path):
    fmus = fmi_build.ensure_built(log=None)
    report = tmp_path / "all.json"
    proc = run_check("--all", "--repeat", REPEAT, "--json", report, timeout=1200)
    data = json.loads(report.read_text())
    assert sorted(r["model"] for r in data["fmus"]) == sorted(fmus)
    failed = [f"{r['model']} {c['check']}: {c['evidence']}" for r in data["fmus"] for c in r["results"]
              if c["status"] == "FAIL"]
    assert not failed and data["failures"] == 0 and proc.returncode == 0, "\n".join(failed) or proc.stderr
    # SKIP only where a check does not apply: no tunable parameter in any of our FMUs, and the
    # Reference has no input to perturb.
    skipped = {(r["model"], c["check"]) for r in data["fmus"] for c in r["results"] if c["status"] == "SKIP"}
    allowed = {(m, "tunable-parameter") for m in fmus} | {("Reference", "nan-input"), ("Reference", "dependencies")}
    assert skipped <= allowed, sorted(skipped - allowed)
