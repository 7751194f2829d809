"""Installed like a package: the wheel built from this checkout (``pip install .``, not
editable), in a fresh virtual environment, gives the documented commands from an empty folder
with the scenarios and data they need: ``python -m fmus build`` and ``check``, ``python -m
orchestrator list`` and ``run``, and a study; and the wheel's version is its FMUs' version."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

import components

ROOT = Path(__file__).resolve().parents[2]
NOT_COPIED = {".git", ".venv", "results", "site", "build", "dist", ".pytest_cache", "__pycache__"}


def _run(args, cwd, env, timeout=900):
    proc = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(map(str, args))} exited {proc.returncode}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


@pytest.mark.slow
def test_the_wheel_installed_in_a_fresh_environment_runs_from_an_empty_folder(tmp_path):
    # The wheel, built from a copy (so that the build's own files stay out of the checkout) of
    # what a clone holds: no built FMUs, no results.
    source = tmp_path / "source"
    shutil.copytree(ROOT, source, ignore=lambda folder, names: [
        n for n in names if n in NOT_COPIED or n.endswith((".fmu", ".pyc", ".egg-info"))])
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "WAVE_NMPC_FMU_DIR")}
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "--wheel-dir", str(tmp_path / "dist"),
          str(source)], tmp_path, env)
    wheel, = (tmp_path / "dist").glob("wave_preview_nmpc-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {"fmus/__main__.py", "scenarios/cpd_W1.toml", "scenarios/paper.toml",
            "components/data/buoy_spectra.csv"} <= set(names)
    assert not [n for n in names if n.startswith("tests/") or n.endswith(".fmu")]

    # A fresh environment with the wheel and its dependencies, nothing of the checkout.
    home = tmp_path / "env"
    venv.EnvBuilder(with_pip=True).create(home)
    python = home / "bin" / "python"
    env = dict(env, PATH=os.pathsep.join([str(home / "bin"), env.get("PATH", "")]), MPLBACKEND="Agg",
               XDG_CACHE_HOME=str(tmp_path / "cache"))
    proc = subprocess.run([python, "-m", "pip", "install", "--quiet", "--no-compile", str(wheel)], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0 and ("No matching distribution" in proc.stderr or "Could not find a version" in proc.stderr):
        pytest.skip(f"the package index does not have the dependencies: {proc.stderr.strip()[-300:]}")
    assert proc.returncode == 0, proc.stderr[-3000:]

    empty = tmp_path / "empty"
    empty.mkdir()
    where = _run([python, "-c", "import components, fmus, scenarios; print(components.__file__)"], empty, env)
    assert Path(where.strip()).is_relative_to(home), "components was imported from outside the environment"
    assert _run([python, "-c", "from importlib.metadata import version; print(version('wave-preview-nmpc'))"],
                empty, env).strip() == components.__version__

    listing = _run([python, "-m", "orchestrator", "list"], empty, env)
    assert "cpd_W1" in listing and "paper" in listing and "NMPC" in listing
    _run([python, "-m", "fmus", "build", "WaveField", "Vehicle", "EKF", "Reference", "CPD"], empty, env)
    assert sorted(p.name for p in (empty / "fmus").glob("*.fmu")) == [
        "CPD.fmu", "EKF.fmu", "Reference.fmu", "Vehicle.fmu", "WaveField.fmu"]
    from fmpy import read_model_description
    assert read_model_description(str(empty / "fmus" / "CPD.fmu")).version == components.__version__
    check = _run([python, "-m", "fmus", "check", "fmus/Reference.fmu", "--repeat", "1",
                  "--checks", "validate,simulate,state"], empty, env)
    assert "FAIL" not in check and check.count("PASS") == 3, check

    # A short study of the installed paper.toml, named as the docs name it: its controller
    # scenarios are found beside it, the workers are this environment's.
    _run([python, "-m", "orchestrator.study", "scenarios/paper.toml", "--cases", "W1", "--controllers", "cpd",
          "--seeds", "1", "--warmup", "60", "--stop", "80", "--workers", "1", "--quiet"], empty, env)
    summary = json.loads((empty / "results" / "paper" / "runs" / "cpd_W1_seed0" / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["versions"]["wave-preview-nmpc"] == components.__version__
    assert (empty / "results" / "paper" / "report.md").is_file()
