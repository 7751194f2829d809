"""The exported SSP archives in OpenModelica's OMSimulator, its command-line tool and its
Python API ("oms3"), as a user runs them (docs/fmi/omsimulator.md): the C-PD, FF and NMPC
loops and a W2 archive give the master's Gauss-Seidel time series of the same scenario.

OMSimulator is not on the Python registry in a form that installs here: it is built from
source (docs/fmi/omsimulator.md) and found through ``OMSIMULATOR_HOME``, its install prefix
(``bin/OMSimulator``, ``lib/OMSimulator``). Without it every test is skipped, saying so.
Each run is a separate process (OMSimulator loads its own copies of the FMU libraries)."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator import ssp
from tests.hosts import wiring as w

HOME = os.environ.get("OMSIMULATOR_HOME")
TOL = 1e-9


def _missing():
    if not HOME:
        return "OMSIMULATOR_HOME is not set (OMSimulator's install prefix; docs/fmi/omsimulator.md)"
    for part in ("bin/OMSimulator", "lib/OMSimulator/__init__.py"):
        if not (Path(HOME) / part).is_file():
            return f"OMSIMULATOR_HOME={HOME} has no {part}"
    return None


pytestmark = [pytest.mark.skipif(_missing() is not None, reason=_missing() or ""), pytest.mark.slow]

PYTHON_API = """
import sys
sys.path.insert(0, sys.argv[1])
from OMSimulator import SSP

model = SSP(sys.argv[2]).instantiate()
model.setFixedStepSize(float(sys.argv[3]))
model.setStopTime(float(sys.argv[4]))
model.setResultFile(sys.argv[5])
model.initialize()
model.simulate()
model.terminate()
model.delete()
"""


def _env():
    # the FMUs' Python packages (numpy, scipy, casadi) for the pythonfmu FMUs inside
    return {**os.environ, "PYTHONPATH": w.python_path()}


def _export(scenario, tmp_path, name):
    archive = tmp_path / f"{name}.ssp"
    ssp.export(scenario, archive)
    return archive


def run_cli(archive, stop, out):
    proc = subprocess.run([str(Path(HOME) / "bin" / "OMSimulator"), f"--stopTime={stop!r}",
                           f"--resultFile={out}", str(archive)], capture_output=True, text=True,
                          timeout=1800, env=_env(), cwd=out.parent)
    assert proc.returncode == 0, f"OMSimulator exited {proc.returncode}:\n{(proc.stdout + proc.stderr)[-3000:]}"
    return proc


def run_python_api(archive, step, stop, out):
    script = out.parent / "oms_python_api.py"
    script.write_text(PYTHON_API)
    proc = subprocess.run([sys.executable, str(script), str(Path(HOME) / "lib"), str(archive), repr(step),
                           repr(stop), str(out)], capture_output=True, text=True, timeout=1800,
                          env=_env(), cwd=out.parent)
    assert proc.returncode == 0, f"the Python API run exited {proc.returncode}:\n{(proc.stdout + proc.stderr)[-3000:]}"
    return proc


def result_columns(path, names):
    """time and the columns of ``names`` (instance.variable) of an OMSimulator result CSV,
    whose columns are named <model>.<system>.<instance>.<variable> (quoted)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip() for h in rows[0]]
    data = np.array([[float(x) for x in r] for r in rows[1:] if r])
    out = {"time": data[:, header.index("time")]}
    for name in names:
        found = [i for i, h in enumerate(header) if h == name or h.endswith("." + name)]
        assert len(found) == 1, f"{name}: columns {[header[i] for i in found]} in {header[:8]}..."
        out[name] = data[:, found[0]]
    return out


def _compare(system, got, what):
    """OMSimulator's columns at the communication points against the master's Gauss-Seidel run."""
    times, ref, result = w.master_series(system)
    assert result.status == "ok", result.message
    names = [v.full for v in system.record]
    # one row per communication point (OMSimulator may add rows at the same times: take the last)
    t = got["time"]
    idx = [int(np.flatnonzero(np.isclose(t, tk, rtol=0, atol=1e-9))[-1]) for tk in times]
    worst = (0.0, "")
    for j, name in enumerate(names):
        err = np.abs(got[name][idx] - ref[:, j])
        k = int(np.argmax(err))
        if err[k] > worst[0]:
            worst = (float(err[k]), f"{name} at t = {times[k]:g} s: {what} {got[name][idx][k]!r}, master {ref[k, j]!r}")
    assert worst[0] <= TOL, worst[1]
    return worst[0]


@pytest.mark.parametrize("loop, stop", [("cpd", 20.0), ("ff", 20.0), ("nmpc", 3.0)])
def test_the_command_line_tool_runs_each_loop_as_the_master(loop, stop, tmp_path):
    """The archive unchanged: the tool takes the system's type and step from the
    org.openmodelica annotation (it aborted without it) and applies every parameter set."""
    path = w.ROOT / "scenarios" / f"{loop}_W1.toml"
    system = w.system_of(w.shortened(path, stop))
    archive = _export(system.scenario, tmp_path, loop)
    out = tmp_path / f"{loop}.csv"
    run_cli(archive, stop, out)
    got = result_columns(out, [v.full for v in system.record])
    assert got["time"][-1] == pytest.approx(stop)
    _compare(system, got, "OMSimulator")


def test_the_python_api_runs_the_archive_as_the_master(tmp_path):
    system = w.system_of(w.shortened(w.ROOT / "scenarios" / "cpd_W1.toml", 20.0))
    archive = _export(system.scenario, tmp_path, "cpd")
    out = tmp_path / "cpd.csv"
    run_python_api(archive, system.scenario.experiment.step, 20.0, out)
    _compare(system, result_columns(out, [v.full for v in system.record]), "OMSimulator (Python API)")


def test_a_w2_archive_runs_w2(tmp_path):
    """The sea state is an Integer parameter, which OMSimulator's parameter-set import applies
    (it drops Strings: the W2 archive used to run W1). The W2 run equals the master's W2 run
    and differs from the W1 run by far more than the tolerance."""
    w2 = w.system_of(w.shortened(w.ROOT / "scenarios" / "cpd_W2.toml", 20.0))
    archive = _export(w2.scenario, tmp_path, "cpd_W2")
    out = tmp_path / "cpd_W2.csv"
    run_cli(archive, 20.0, out)
    got = result_columns(out, [v.full for v in w2.record])
    _compare(w2, got, "OMSimulator")
    w1 = w.system_of(w.shortened(w.ROOT / "scenarios" / "cpd_W1.toml", 20.0))
    _, ref_w1, _ = w.master_series(w1)
    names = [v.full for v in w1.record]
    assert names == [v.full for v in w2.record]
    x = names.index("vehicle.eta.x")
    assert np.abs(got["vehicle.eta.x"][-1] - ref_w1[-1, x]) > 1e-3
