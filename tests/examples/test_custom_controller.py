"""The example of docs/guide/own-controller.md, as a user makes it: the plain pythonfmu
controller of examples/custom_controller/ built with ``pythonfmu build``, checked with
``python -m fmus check`` and run in its scenario in place of the C-PD.

The zero-delay claim is checked against a second implementation of the law, on the recorded
signals: mu_k equals the law of the estimate and the reference of the same t_k. The same
controller computing mu in do_step (the mistake the guide warns of) gives the law of t_{k-1},
and the master says so in the run's notes."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator import cli

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "custom_controller"
KP = np.array([4.0, 4.5, 6.0])
KV = np.array([1.25, 1.5, 0.16])


def law(x_hat: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """The example's law on rows of x_hat (6) and x_ref (3), written again with numpy."""
    c, s = np.cos(x_hat[:, 2]), np.sin(x_hat[:, 2])
    ex, ez = x_ref[:, 0] - x_hat[:, 0], x_ref[:, 1] - x_hat[:, 1]
    e = np.column_stack([c * ex - s * ez, s * ex + c * ez, x_ref[:, 2] - x_hat[:, 2]])
    return np.clip(KV * (KP * e - x_hat[:, 3:]), -1.0, 1.0)


def pythonfmu_build(script: Path, dest: Path, name: str) -> Path:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(dest),
                           "--handle-state", "--serialize-state"], cwd=dest, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return dest / f"{name}.fmu"


def late_variant(tmp_path: Path) -> Path:
    """The example with mu computed in do_step from the inputs of that step and held."""
    text = (EXAMPLE / "pd_controller.py").read_text()
    edits = [("class PDController(", "class LatePDController("),
             ("getter=lambda i=i: self.mu()[i]", "getter=lambda i=i: self._held[i]"),
             ("        return True           # no state: the law is static",
              "        self._held = self.mu()\n        return True"),
             ("        self._refused = None          #", "        self._held = [0.0, 0.0, 0.0]\n        self._refused = None  #")]
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    script = tmp_path / "late_pd_controller.py"
    script.write_text(text)
    return script


def scenario(tmp_path: Path, fmu: Path) -> Path:
    text = (EXAMPLE / "pd_W1.toml").read_text()
    for old, new in (('fmu = "PDController.fmu"', f'fmu = "{fmu}"'), ("stop = 600.0", "stop = 12.0"),
                     ("warmup = 300.0", "warmup = 2.0")):
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / f"{fmu.stem}.toml"
    path.write_text(text)
    return path


def recorded(folder: Path):
    with open(folder / "timeseries.csv") as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(folder / "timeseries.csv", delimiter=",", skiprows=1)
    cols = lambda prefix: data[:, [i for i, h in enumerate(header) if h.startswith(prefix)]]  # noqa: E731
    return cols("ekf.x_hat."), cols("reference.x_ref."), cols("controller.mu.")


@pytest.mark.slow
def test_the_example_builds_checks_and_runs_without_delay(tmp_path, capsys):
    fmu = pythonfmu_build(EXAMPLE / "pd_controller.py", tmp_path, "PDController")
    check = subprocess.run([sys.executable, "-m", "fmus", "check", str(fmu), "--repeat", "1"], cwd=ROOT,
                           capture_output=True, text=True, timeout=900)
    assert check.returncode == 0, check.stdout + check.stderr
    assert "0 of 14 checks failed" in check.stdout and "FAIL" not in check.stdout

    out = tmp_path / "run"
    assert cli.main(["run", str(scenario(tmp_path, fmu)), "--out", str(out), "--quiet"]) == 0
    assert "feedthrough" not in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and not any(n.startswith("feedthrough:") for n in summary["notes"])
    x_hat, x_ref, mu = recorded(out)
    assert np.abs(mu).max() > 0.05                       # the vehicle is driven, in waves
    np.testing.assert_allclose(mu, law(x_hat, x_ref), rtol=0, atol=1e-12)


@pytest.mark.slow
def test_a_controller_that_computes_mu_in_do_step_is_named_with_the_delay(tmp_path, capsys):
    fmu = pythonfmu_build(late_variant(tmp_path), tmp_path, "LatePDController")
    out = tmp_path / "run"
    assert cli.main(["run", str(scenario(tmp_path, fmu)), "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    notes = [n for n in summary["notes"] if n.startswith("feedthrough:")]
    assert len(notes) == 1
    assert notes[0].startswith("feedthrough: controller.mu (mu.surge, mu.heave, mu.pitch) of controller (FMU "
                               "LatePDController) does not change when x_hat.x, x_hat.depth, x_hat.theta and 6 more "
                               "change, though the Gauss-Seidel schedule sets them before reading it")
    assert "it is computed in fmi2DoStep, so the loop runs with a one-step delay" in notes[0]
    assert "docs/guide/own-controller.md" in notes[0]
    assert f"warning: {notes[0]}" in err
    x_hat, x_ref, mu = recorded(out)
    np.testing.assert_allclose(mu[1:], law(x_hat, x_ref)[:-1], rtol=0, atol=1e-12)   # mu_k from t_(k-1)
    assert np.abs(mu[1:] - law(x_hat, x_ref)[1:]).max() > 1e-3
