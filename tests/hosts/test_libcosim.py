"""The FMUs in libcosim (through libcosimpy's API: each FMU added as a slave, the parameters
as initial values, the scalar connections, fixed 0.1 s steps), on the C-PD loop of
``scenarios/cpd_W1.toml`` (20 s).

libcosim steps Jacobi style, and it initialises consistently: in Initialization Mode it
reads the outputs and sets the connected inputs, pass after pass, so at t = 0 every input holds
its source's initial value. The project's master in Jacobi mode does the same before t = 0
(orchestrator/master.py), so libcosim gives the master's Jacobi time series, t = 0 included,
with noise-free sensors and with the scenario's sensor noise alike; its t = 0 values are the
master's Gauss-Seidel ones (read in Initialization Mode), and the whole run is the C host's
Jacobi run, whose Initialization Mode exchange follows the Gauss-Seidel order.

Skipped, saying why, when libcosimpy is not importable (``pip install libcosimpy``)."""
import numpy as np
import pytest

from tests.hosts import cosim
from tests.hosts import wiring as w

STOP = 20.0
TOL = 1e-9
NOISE_FREE = {"vehicle": {f"sigma.{s}": 0.0 for s in ("x", "depth", "theta", "u", "w", "q")}}

_why = cosim.available()
pytestmark = pytest.mark.skipif(_why is not None, reason=_why or "")


def _scenario(**kwargs):
    return w.shortened(w.ROOT / "scenarios" / "cpd_W1.toml", STOP, **kwargs)


def _assert_same(names, times, got, want, what):
    err = np.abs(got - want)
    k, j = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= TOL, (f"{names[j]} at t = {times[k]:g} s: libcosim {got[k, j]!r}, "
                              f"{what} {want[k, j]!r}")


@pytest.fixture(scope="module")
def system():
    return w.system_of(_scenario())


@pytest.fixture(scope="module")
def libcosim_run(system):
    return cosim.run(system, system.record)


@pytest.mark.parametrize("noise", ["noise-free sensors", "the scenario's sensor noise"])
def test_libcosim_equals_master_jacobi(noise, system, libcosim_run):
    """The whole run, t = 0 included."""
    if noise == "noise-free sensors":
        system = w.system_of(_scenario(parameters=NOISE_FREE))
        t, data, _ = cosim.run(system, system.record)
    else:
        t, data, _ = libcosim_run
    times, ref, result = w.master_series(system, "jacobi")
    assert result.status == "ok", result.message
    n = system.scenario.experiment.n_steps
    assert data.shape == ref.shape == (n + 1, len(system.record))
    np.testing.assert_allclose(t, times, rtol=0, atol=1e-12)
    _assert_same([v.full for v in system.record], times, data, ref, "master (Jacobi)")
    assert np.ptp(ref, axis=0).max() > 1.0


def test_libcosim_starts_from_the_initial_values(system, libcosim_run):
    """Sensor noise on: libcosim's t = 0 values are the master's Gauss-Seidel ones."""
    times, ref, result = w.master_series(system, "gauss-seidel")
    assert result.status == "ok", result.message
    t, data, _ = libcosim_run
    assert t[0] == 0.0
    _assert_same([v.full for v in system.record], times[:1], data[:1], ref[:1], "master (Gauss-Seidel) at t = 0")


def test_libcosim_equals_c_host_jacobi(system, libcosim_run, tmp_path):
    """Sensor noise on: the whole run equals the C host's Jacobi run."""
    if w.compiler() is None:
        pytest.skip("no C compiler: neither $CC nor cc is on PATH")
    exe = w.compile_host(tmp_path)
    wiring = w.write_wiring(system, tmp_path / "jacobi", "jacobi")
    proc = w.run_host(exe, wiring, tmp_path / "out.csv")
    assert "steps of" in proc.stderr, f"C host exited with {proc.returncode}:\n{proc.stderr[-4000:]}"
    _, host = w.read_csv(tmp_path / "out.csv")
    t, data, _ = libcosim_run
    np.testing.assert_allclose(t, host[:, 0], rtol=0, atol=1e-12)
    _assert_same([v.full for v in system.record], t, data, host[:, 1:], "C host (Jacobi)")
