"""The FMUs in a plain C host (``fmi2_host.c``, FMI 2.0 calls only, one library copy per
FMU): the C-PD loop of ``scenarios/cpd_W1.toml`` (20 s) gives the project's master's time
series to 1e-9 from t = 0 on, the host reads the t = 0 outputs already in Initialization Mode,
every run exits with code 0, and an FMU error ends the run with a message and exit code 1;
3 s of the NMPC loop (``scenarios/nmpc_W1.toml``) give the master's time series too, and so
does its consistent-physics version with the preview valid, whose load Jacobian ``dtau_dnu``
is not zero.

Needs a C compiler (``cc``, or ``$CC``) and a shared libpython; skipped, saying which is
missing, without them. ``HOSTS_EXIT_RUNS`` sets how many runs must exit 0 (default 3;
``benchmarks/exit_soak.py`` runs many more)."""
import os
import re

import numpy as np
import pytest

from tests.hosts import wiring as w

pytestmark = pytest.mark.slow   # compiles a C host and co-simulates

STOP = 20.0
TOL = 1e-9
EXIT_RUNS = int(os.environ.get("HOSTS_EXIT_RUNS", "3"))


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return w.host_or_skip(tmp_path_factory.mktemp("c_host"))


@pytest.fixture(scope="module")
def system():
    return w.system_of(w.shortened(w.ROOT / "scenarios" / "cpd_W1.toml", STOP))


@pytest.fixture(scope="module")
def reference(system):
    """The master's run (Gauss-Seidel): times, recorded values."""
    times, ref, result = w.master_series(system)
    assert result.status == "ok", result.message
    return times, ref


@pytest.fixture(scope="module")
def wiring(system, tmp_path_factory):
    """The C-PD system's wiring file (Gauss-Seidel, the master's default)."""
    return w.write_wiring(system, tmp_path_factory.mktemp("wiring"))


def _run(host, wiring, out, init=None):
    """The CSV of a run that did all its steps (how it exits is test_c_host_exits_cleanly's)."""
    proc = w.run_host(host, wiring, out, init)
    assert "steps of" in proc.stderr, f"C host exited with {proc.returncode}; stderr:\n{proc.stderr[-4000:]}"
    return w.read_csv(out)


def test_c_host_equals_master(host, system, reference, wiring, tmp_path):
    times, ref = reference
    header, data = _run(host, wiring, tmp_path / "out.csv")
    assert header == ["time"] + [v.full for v in system.record]
    n = system.scenario.experiment.n_steps
    assert data.shape == (n + 1, 1 + len(system.record))
    np.testing.assert_array_equal(data[:, 0], times)          # t_k = start + k h, t_0 included
    err = np.abs(data[:, 1:] - ref)
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= TOL, (f"{header[1 + worst[1]]} at t = {times[worst[0]]:g} s: C host "
                              f"{data[worst[0], 1 + worst[1]]!r}, master {ref[worst]!r}")
    assert np.ptp(ref, axis=0).max() > 1.0                     # the loop did move


def test_c_host_reads_outputs_in_initialization_mode(host, system, reference, wiring, tmp_path):
    """The outputs the host reads in Initialization Mode (after setting the parameters and
    exchanging once) are the master's t = 0 values, not start values."""
    times, ref = reference
    _run(host, wiring, tmp_path / "out.csv", tmp_path / "init.csv")
    header, init = w.read_csv(tmp_path / "init.csv")
    assert init.shape == (1, 1 + len(system.record))
    err = np.abs(init[0, 1:] - ref[0])
    assert err.max() <= TOL, (f"{header[1 + int(np.argmax(err))]}: in Initialization Mode "
                              f"{init[0, 1 + int(np.argmax(err))]!r}, master at t = 0 "
                              f"{ref[0, int(np.argmax(err))]!r}")


def test_c_host_exits_cleanly(host, wiring, tmp_path):
    codes, last = [], ""
    for i in range(EXIT_RUNS):
        proc = w.run_host(host, wiring, tmp_path / f"out{i}.csv")
        codes.append(proc.returncode)
        if proc.returncode != 0:
            last = proc.stderr[-2000:]
    assert codes == [0] * EXIT_RUNS, f"exit codes {codes}; last failure's stderr:\n{last}"


def test_c_host_reports_an_fmu_error(host, system, wiring, tmp_path):
    """A parameter the Reference FMU refuses: the FMU logs why, a call fails at t = 0 (the
    FMUs refuse the first step with fmi2Discard), the host names the instance, the function
    and the status, frees the instances and exits with 1 (not a crash)."""
    text = wiring.read_text()
    ref = system.instances["reference"]
    order = list(system.schedule("gauss-seidel").order)
    vr = ref.variables["mission_duration"].vr
    line = next(l for l in text.splitlines()
                if l.startswith(f"parameter {order.index('reference')} real {vr} "))
    bad = tmp_path / "wiring.txt"
    bad.write_text(text.replace(line, f"parameter {order.index('reference')} real {vr} 2.5"))
    proc = w.run_host(host, bad, tmp_path / "out.csv")
    assert proc.returncode == 1, f"exit code {proc.returncode}; stderr:\n{proc.stderr[-4000:]}"
    assert re.search(r"\(FMU \w+\) failed at t = 0 s: fmi2\w+ returned (Discard|Error|Fatal)", proc.stderr)
    assert "mission_duration" in proc.stderr


def test_c_host_runs_the_nmpc_loop(host, tmp_path):
    """The NMPC loop (3 s of ``scenarios/nmpc_W1.toml``: six FMUs, the NMPC's 313 inputs, the
    DSWP's horizon): every recorded variable but the solver's wall time equals the master's."""
    system = w.system_of(w.shortened(w.ROOT / "scenarios" / "nmpc_W1.toml", 3.0))
    times, ref, result = w.master_series(system)
    assert result.status == "ok", result.message
    header, data = _run(host, w.write_wiring(system, tmp_path / "nmpc"), tmp_path / "out.csv")
    keep = [j for j, v in enumerate(system.record) if v.full != "controller.stats.solve_time"]
    assert len(keep) == len(system.record) - 1
    np.testing.assert_array_equal(data[:, 0], times)
    err = np.abs(data[:, 1:][:, keep] - ref[:, keep])
    k, j = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= TOL, (f"{header[1 + keep[j]]} at t = {times[k]:g} s: C host "
                              f"{data[k, 1 + keep[j]]!r}, master {ref[k, keep[j]]!r}")


@pytest.mark.slow
def test_c_host_runs_the_robust_rti_nmpc_loop_and_exits_cleanly(host, tmp_path):
    """3 s of ``scenarios/nmpc_robust_W1.toml`` (the real-time iteration, DAQP and the
    compiled linearisation loaded in the FMU's process, the soft state set): the master's
    time series but the solver's wall time, and every run exits with code 0."""
    system = w.system_of(w.shortened(w.ROOT / "scenarios" / "nmpc_robust_W1.toml", 3.0))
    times, ref, result = w.master_series(system)
    assert result.status == "ok", result.message
    wiring = w.write_wiring(system, tmp_path / "rti")
    header, data = _run(host, wiring, tmp_path / "out.csv")
    keep = [j for j, v in enumerate(system.record) if v.full != "controller.stats.solve_time"]
    np.testing.assert_array_equal(data[:, 0], times)
    assert np.abs(data[:, 1:][:, keep] - ref[:, keep]).max() <= TOL
    codes = [w.run_host(host, wiring, tmp_path / f"exit{i}.csv").returncode for i in range(EXIT_RUNS)]
    assert codes == [0] * EXIT_RUNS


def test_c_host_runs_the_consistent_nmpc_loop_with_its_load_jacobian(host, tmp_path):
    """The NMPC loop in the consistent physics, where the DSWP's preview carries a non-zero
    ``dtau_dnu`` (459 values a step) that the NMPC's linearised load takes: 28 s of
    ``scenarios/nmpc_W1.toml`` with the vehicle 10 m from the buoy and a 20 s record (the
    predictable window of 0.4-1 Hz then covers the 2 s horizon once the record is full); the
    states, controls, the preview's flag and its Jacobian equal the master's."""
    from orchestrator import scenario as sc
    path = w.ROOT / "scenarios" / "nmpc_W1.toml"
    data = sc.read_toml(path)
    data["physics"] = {"preset": "consistent"}
    dswp = dict(data["fmus"]["dswp"])
    dswp["parameters"] = {**dswp.get("parameters", {}), "record_length": 20.0, "f_min": 0.4, "f_max": 1.0}
    data["fmus"] = {**data["fmus"], "dswp": dswp}
    data["geometry"] = {**data["geometry"], "buoy_distance": 10.0}
    data["experiment"] = {**data["experiment"], "stop": 28.0, "warmup": 20.0}
    data["output"] = {"record": ["vehicle.eta", "vehicle.nu", "controller.mu", "dswp.preview_valid",
                                 "dswp.dtau_dnu"]}
    system = w.system_of(sc.parse(data, default_name="nmpc_consistent_short", base_dir=path.parent, source=path))
    times, ref, result = w.master_series(system)
    assert result.status == "ok", result.message
    names = [v.full for v in system.record]
    jac = [j for j, n in enumerate(names) if n.startswith("dswp.dtau_dnu")]
    assert len(jac) == 9 * 51 and np.abs(ref[:, jac]).max() > 0.1     # the Jacobian is in play
    assert ref[:, names.index("dswp.preview_valid")].sum() >= 60        # the NMPC takes it for 6 s
    header, out = _run(host, w.write_wiring(system, tmp_path / "nmpc_consistent"), tmp_path / "out.csv")
    assert header == ["time"] + names
    np.testing.assert_array_equal(out[:, 0], times)
    err = np.abs(out[:, 1:] - ref)
    k, j = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= TOL, f"{names[j]} at t = {times[k]:g} s: C host {out[k, 1 + j]!r}, master {ref[k, j]!r}"


@pytest.mark.slow
@pytest.mark.parametrize("how", ["no-free", "no-terminate"])
def test_a_host_that_exits_without_freeing_the_fmus_exits_cleanly(host, tmp_path, how):
    """The C host returning from main with every instance still allocated (fmi2FreeInstance
    skipped, or fmi2Terminate too), on 2 s of the NMPC loop (all five of its CasADi-using
    FMUs): exit code 0, every run. The FMUs' exit path (components/fmi/teardown.py) was set up
    when they were initialised, so nothing depends on the host's last calls."""
    wiring = w.write_wiring(w.system_of(w.shortened(w.ROOT / "scenarios" / "nmpc_W1.toml", 2.0)), tmp_path)
    codes = [w.run_host(host, wiring, tmp_path / f"out{i}.csv", env={"FMI2_HOST_EXIT": how}).returncode
             for i in range(EXIT_RUNS)]
    assert codes == [0] * EXIT_RUNS, codes
    assert len(w.read_csv(tmp_path / "out0.csv")[1]) == 21


@pytest.mark.slow
@pytest.mark.parametrize("how", ["no-free", "no-terminate", "instantiated-only"])
def test_an_fmpy_host_that_exits_without_freeing_the_fmus_exits_cleanly(tmp_path, how):
    """The same in a Python host: FMPy instances of the Vehicle and NMPC FMUs stepped and left
    allocated (and not terminated) when the interpreter exits, or only instantiated (a host
    that looked at an FMU and stopped: the exit path is set up at instantiation too)."""
    import subprocess
    import sys

    from components.fmi import build
    paths = build.ensure_built(["Vehicle", "NMPC"], log=None)
    script = tmp_path / "leave.py"
    script.write_text(
        "import sys\n"
        "from fmpy import extract, read_model_description\n"
        "from fmpy.fmi2 import FMU2Slave\n"
        "keep = []\n"
        "for path in sys.argv[2:]:\n"
        "    md = read_model_description(path)\n"
        "    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),\n"
        "                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName='x')\n"
        "    f.instantiate()\n"
        "    if sys.argv[1] == 'instantiated-only':\n"
        "        keep.append(f)\n"
        "        continue\n"
        "    f.setupExperiment(startTime=0.0)\n"
        "    f.enterInitializationMode(); f.exitInitializationMode()\n"
        "    for k in range(3):\n"
        "        f.doStep(0.1 * k, 0.1)\n"
        "    if sys.argv[1] == 'no-free':\n"
        "        f.terminate()\n"
        "    keep.append(f)\n")
    codes = [subprocess.run([sys.executable, str(script), how, *map(str, paths.values())],
                            capture_output=True, text=True, timeout=600).returncode for _ in range(EXIT_RUNS)]
    assert codes == [0] * EXIT_RUNS, codes
