"""The NMPC's solves and the DSWP's predictions per communication point, counted inside the
FMUs (``tests/support/solve_count``) in real hosts on the NMPC loop of
``scenarios/nmpc_W1.toml``: the project's master (Gauss-Seidel and Jacobi) and the C host
reading every output before it sets the inputs and again after (OMSimulator's order).

What each FMU guarantees (docs/fmi/index.md, "Solves per step"): at most one solve and one
prediction per communication point and set of input values, and no problem solved twice. A
master that reads the outputs before it sets the new inputs reads them with the last step's
inputs, a second set (the outputs are direct feedthrough: FMI 2.0 has them computed from the
inputs they are read with), so there the NMPC solves twice per step and the DSWP predicts twice
in the get-set-get host; the reads before the inputs are set change nothing the step does (the
get-set-get host's time series equal the master's). With the lag compensation
(``lag_steps = 2``) the outputs are the held command and every master solves once per step.
Each run is a separate process (the counts are those of a fresh process)."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from tests.hosts import wiring as w

pytestmark = pytest.mark.slow   # co-simulates the NMPC loop in fresh processes

HOOK = w.ROOT / "tests" / "support" / "solve_count"
STOP = 1.0

# argv: algorithm, stop, lag_steps, the CSV of the recorded values
MASTER = """
import sys
import numpy as np
from tests.hosts import wiring as w
system = w.system_of(w.shortened(w.ROOT / "scenarios" / "nmpc_W1.toml", float(sys.argv[2]),
                                 parameters={"controller": {"lag_steps": int(sys.argv[3])}}))
times, data, result = w.master_series(system, sys.argv[1])
assert result.status == "ok", result.message
np.savetxt(sys.argv[4], np.column_stack([times, data]), delimiter=",")
"""


def _counts(path):
    counts = json.loads(path.read_text())
    assert len(counts["solves"]) == round(STOP / 0.1), counts     # one segment per step
    return counts


def run_master(algorithm, lag_steps, tmp_path):
    """(the counts, the recorded values with the time first) of the master's run."""
    out, csv = tmp_path / f"{algorithm}_{lag_steps}.json", tmp_path / f"{algorithm}_{lag_steps}.csv"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HOOK), str(w.ROOT)]), "SOLVE_COUNT_OUT": str(out)}
    proc = subprocess.run([sys.executable, "-c", MASTER, algorithm, repr(STOP), str(lag_steps), str(csv)],
                          capture_output=True, text=True, env=env, cwd=w.ROOT, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return _counts(out), np.loadtxt(csv, delimiter=",")


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return w.host_or_skip(tmp_path_factory.mktemp("c_host"))


def test_gauss_seidel_and_jacobi_master(tmp_path):
    """Gauss-Seidel: one solve and one prediction per step. Jacobi: the outputs read at t_k
    with the inputs of t_{k-1}, then the step with those of t_k: two solves per step, two
    problems, none repeated; one prediction (the DSWP's step needs none)."""
    gs, _ = run_master("gauss-seidel", 0, tmp_path)
    assert gs["solves"] == [1] * len(gs["solves"]) and gs["predictions"] == [1] * len(gs["predictions"]), gs
    assert gs["repeated"] == 0
    jacobi, _ = run_master("jacobi", 0, tmp_path)
    assert jacobi["solves"][1:] == [2] * (len(jacobi["solves"]) - 1), jacobi
    assert jacobi["predictions"][1:] == [1] * (len(jacobi["predictions"]) - 1), jacobi
    assert jacobi["repeated"] == 0, jacobi


def test_jacobi_master_with_the_lag_compensation_solves_once_per_step(tmp_path):
    counts, _ = run_master("jacobi", 2, tmp_path)
    assert counts["solves"][1:] == [1] * (len(counts["solves"]) - 1), counts
    assert counts["repeated"] == 0, counts


def test_a_host_that_reads_before_and_after_setting_the_inputs(host, tmp_path):
    """The C host with OMSimulator's order (every output read after the step, then the
    Gauss-Seidel exchange): two solves and two predictions per step, on two sets of inputs, no
    problem solved twice, and the time series of the master's Gauss-Seidel run (but the solve's
    wall time): the reads before the inputs are set leave the step unchanged."""
    system = w.system_of(w.shortened(w.ROOT / "scenarios" / "nmpc_W1.toml", STOP,
                                     parameters={"controller": {"lag_steps": 0}}))
    wiring = w.write_wiring(system, tmp_path / "wiring", peek=True)
    count_file = tmp_path / "host.json"
    proc = w.run_host(host, wiring, tmp_path / "host.csv", env={
        "PYTHONPATH": os.pathsep.join([str(HOOK), w.python_path()]), "SOLVE_COUNT_OUT": str(count_file)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    counts = _counts(count_file)
    assert counts["solves"][1:] == [2] * (len(counts["solves"]) - 1), counts
    assert counts["predictions"][1:] == [2] * (len(counts["predictions"]) - 1), counts
    assert counts["repeated"] == 0, counts
    _, data = w.read_csv(tmp_path / "host.csv")
    _, ref = run_master("gauss-seidel", 0, tmp_path)
    keep = [1 + j for j, v in enumerate(system.record) if v.full != "controller.stats.solve_time"]
    np.testing.assert_array_equal(data[:, 0], ref[:, 0])
    np.testing.assert_array_equal(data[:, keep], ref[:, keep])
