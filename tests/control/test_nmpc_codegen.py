"""The NMPC's compiled backend (``components.control.codegen``): the NLP evaluated as
compiled C solves the same problems as CasADi's virtual machine (a second implementation
of the same functions), the disk cache is reused and never stale, and every way compiling
can fail falls back to the virtual machine with a warning that says why."""
import os
import subprocess

import numpy as np
import pytest

from components.control import codegen
from components.control.nmpc import NMPC
from components.control.nmpc_ocp import NX, OcpConfig, TrackingOcp

pytestmark = pytest.mark.slow   # compiles the NMPC's C library

X0 = np.array([50.0, 8.0, 0.0, 0.05, -0.02, 0.01])
SMALL = dict(N=6, Q=(250.0, 250.0, 5.0e4), P=(250.0, 250.0, 5.0e4))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache folder of the test's own."""
    folder = tmp_path / "cache"
    monkeypatch.setenv(codegen.CACHE_ENV, str(folder))
    return folder


def problem(ocp, k):
    """A problem off the reference, with a varying load, and its cold initial guess."""
    N = ocp.config.N
    x_hat = X0 + np.array([0.3, -0.2, 0.05, 0.0, 0.0, 0.0]) * np.cos(k)
    ref = np.tile([50.0 + 0.1 * k, 8.0, 0.0], (N, 1))
    tau_E = np.column_stack([40.0 * np.sin(0.7 * np.arange(N) + k), -30.0 * np.cos(0.7 * np.arange(N)),
                             np.full(N, 2.0)])
    w0 = ocp.layout.pack(np.tile(x_hat, (N + 1, 1)), np.zeros((N, 3)))
    return x_hat, ref, tau_E, np.array([0.1, -0.1, 0.0]), w0, np.zeros(ocp.config.n_w), np.zeros(ocp.config.n_g)


@pytest.mark.parametrize("solver, hessian", [("ipopt", "exact"), ("sqpmethod", "gauss-newton"),
                                             ("ipopt", "gauss-newton")])
def test_compiled_and_virtual_machine_give_the_same_solutions(cache, solver, hessian):
    """Same iterates to rounding: the same plans, iteration counts and verdicts."""
    config = OcpConfig(solver=solver, hessian=hessian, **SMALL)
    compiled = TrackingOcp(config)
    interpreted = TrackingOcp(OcpConfig(solver=solver, hessian=hessian, codegen=False, **SMALL))
    assert compiled.compiled and compiled.codegen_error is None and not interpreted.compiled
    for k in range(4):
        a, b = compiled.solve(*problem(compiled, k)), interpreted.solve(*problem(interpreted, k))
        assert a.success and b.success
        assert a.iterations == b.iterations
        np.testing.assert_allclose(a.w, b.w, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.lam_g, b.lam_g, rtol=1e-7, atol=1e-7)
        # and the plan is a plan: its first state is the estimate
        np.testing.assert_allclose(a.w[:NX], problem(compiled, k)[0], atol=1e-9)


def test_a_cached_library_is_reused_and_another_problem_gets_its_own(cache, monkeypatch):
    TrackingOcp(OcpConfig(**SMALL))
    libraries = sorted(cache.glob("*.so"))
    assert len(libraries) == 1

    def no_compiler(*args, **kwargs):
        raise AssertionError("compiled again although the library is cached")
    monkeypatch.setattr(subprocess, "run", no_compiler)
    again = TrackingOcp(OcpConfig(**SMALL))
    assert again.compiled and sorted(cache.glob("*.so")) == libraries
    monkeypatch.undo()
    monkeypatch.setenv(codegen.CACHE_ENV, str(cache))
    # another weight is another problem: another library, never the stale one
    TrackingOcp(OcpConfig(**{**SMALL, "Q": (250.0, 250.0, 1.0e3)}))
    assert len(list(cache.glob("*.so"))) == 2
    assert not list(cache.glob(".*")), "no temporary files are left in the cache"


def test_a_broken_cached_library_is_rebuilt(cache):
    TrackingOcp(OcpConfig(**SMALL))
    (library,) = cache.glob("*.so")
    library.write_bytes(b"not a shared library")
    with pytest.warns(RuntimeWarning, match="SHA-256 does not match"):
        rebuilt = TrackingOcp(OcpConfig(**SMALL))
    assert rebuilt.compiled
    assert library.read_bytes()[:4] == b"\x7fELF"


@pytest.mark.parametrize("cc, why", [("/nonexistent/cc", "no C compiler found"),
                                     ("false", "failed (exit 1)"),
                                     ("gcc '-O2", "is not a command line")])
def test_without_a_working_compiler_it_runs_in_the_virtual_machine(cache, monkeypatch, cc, why):
    monkeypatch.setenv("CC", cc)
    ocp = TrackingOcp(OcpConfig(**SMALL))
    assert not ocp.compiled and why in ocp.codegen_error
    reference = TrackingOcp(OcpConfig(codegen=False, **SMALL))
    a, b = ocp.solve(*problem(ocp, 0)), reference.solve(*problem(reference, 0))
    assert a.success and np.array_equal(a.w, b.w)


def test_every_nmpc_on_the_fallback_warns_saying_why(cache, monkeypatch):
    """The problem is built once per process and shared; each NMPC built on it warns."""
    monkeypatch.setenv("CC", "/nonexistent/cc")
    config = dict(N=5, terminal_radius=0.4567, timing=False)
    for _ in range(2):
        with pytest.warns(RuntimeWarning, match="virtual machine.*no C compiler found"):
            controller = NMPC(**config)
        assert not controller.ocp.compiled


@pytest.mark.parametrize("make_unusable", ["file-in-the-way", "unreadable"])
def test_an_unusable_cache_folder_falls_back(tmp_path, monkeypatch, make_unusable):
    if make_unusable == "file-in-the-way":
        blocker = tmp_path / "a-file"
        blocker.write_text("")
        folder = blocker / "cache"
    else:
        if os.geteuid() == 0:
            pytest.skip("root reads any folder")
        folder = tmp_path / "locked"
        folder.mkdir()
        folder.chmod(0)
    monkeypatch.setenv(codegen.CACHE_ENV, str(folder))
    ocp = TrackingOcp(OcpConfig(**SMALL))
    assert not ocp.compiled and "cannot write the compiled library" in ocp.codegen_error


def test_the_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv(codegen.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert codegen.cache_dir() == tmp_path / "wave-preview-nmpc"
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path / "mine"))
    assert codegen.cache_dir() == tmp_path / "mine"


def test_codegen_must_be_a_flag():
    with pytest.raises(ValueError, match="codegen must be True or False"):
        OcpConfig(codegen="yes")
