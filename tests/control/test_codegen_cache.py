"""The compile cache is safe (docs/reliability.md): a library is loaded only once verified
against the key and SHA-256 recorded when it was built; a truncated, foreign or modified
library is rebuilt with a warning; the folder is private, a folder others can write is
refused for a private fallback; concurrent builders (two processes) are safe."""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from components.control import codegen
from components.control.nmpc_ocp import OcpConfig, TrackingOcp

pytestmark = pytest.mark.slow   # each test compiles the NMPC's C library: 5-20 s of CPU

SMALL = dict(N=6, Q=(250.0, 250.0, 5.0e4), P=(250.0, 250.0, 5.0e4))
OTHER = dict(N=7, Q=(250.0, 250.0, 5.0e4), P=(250.0, 250.0, 5.0e4))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv(codegen.CACHE_ENV, str(folder))
    return folder


def only_library(folder: Path) -> Path:
    (lib,) = folder.glob("*.so")
    return lib


def test_the_folder_is_created_private_and_each_library_has_its_record(cache):
    TrackingOcp(OcpConfig(**SMALL))
    assert cache.stat().st_mode & 0o777 == 0o700
    lib = only_library(cache)
    record = json.loads(lib.with_suffix(".json").read_text())
    assert len(record["key"]) == 64 and record["key"].startswith(lib.stem.split("_")[-1])
    assert record["sha256"] == codegen._sha256(lib) and record["bytes"] == lib.stat().st_size


def test_a_truncated_library_is_rebuilt_not_loaded(cache):
    TrackingOcp(OcpConfig(**SMALL))
    lib = only_library(cache)
    good = lib.read_bytes()
    lib.write_bytes(good[: len(good) // 2])      # an ELF file cut short: loading it is SIGBUS
    with pytest.warns(RuntimeWarning, match="truncated or modified"):
        ocp = TrackingOcp(OcpConfig(**SMALL))
    assert ocp.compiled and lib.read_bytes() == good


def test_another_configurations_library_is_rebuilt_not_loaded(cache):
    TrackingOcp(OcpConfig(**SMALL))
    TrackingOcp(OcpConfig(**OTHER))
    small, other = sorted(cache.glob("*.so"), key=lambda p: p.stat().st_mtime_ns)
    good = small.read_bytes()
    # a valid library of another problem, with its record, copied over this one
    small.write_bytes(other.read_bytes())
    small.with_suffix(".json").write_text(other.with_suffix(".json").read_text())
    with pytest.warns(RuntimeWarning, match="another configuration"):
        ocp = TrackingOcp(OcpConfig(**SMALL))
    assert ocp.compiled and small.read_bytes() == good
    sol = ocp.solve(*__import__("tests.control.test_nmpc_codegen", fromlist=["problem"]).problem(ocp, 0))
    assert sol.success


def test_a_tampered_library_is_rebuilt_not_loaded(cache):
    TrackingOcp(OcpConfig(**SMALL))
    lib = only_library(cache)
    data = bytearray(lib.read_bytes())
    data[-100] ^= 0xFF                             # same size, still ELF, other code
    lib.write_bytes(bytes(data))
    with pytest.warns(RuntimeWarning, match="SHA-256 does not match"):
        assert TrackingOcp(OcpConfig(**SMALL)).compiled
    assert codegen.verify(lib, json.loads(lib.with_suffix(".json").read_text())["key"]) is None


def test_a_library_without_its_record_is_rebuilt(cache):
    TrackingOcp(OcpConfig(**SMALL))
    only_library(cache).with_suffix(".json").unlink()
    with pytest.warns(RuntimeWarning, match="no valid record"):
        assert TrackingOcp(OcpConfig(**SMALL)).compiled


def test_an_unloadable_library_with_a_matching_record_is_rebuilt_with_a_warning(cache):
    """Verified but not loadable (e.g. built broken): it used to be rebuilt silently."""
    TrackingOcp(OcpConfig(**SMALL))
    lib = only_library(cache)
    garbage = b"\x7fELF but not a library"
    lib.write_bytes(garbage)
    record = json.loads(lib.with_suffix(".json").read_text())
    lib.with_suffix(".json").write_text(json.dumps({**record, "sha256": codegen._sha256(lib)}))
    with pytest.warns(RuntimeWarning, match=rf"the cached library {lib} could not be loaded: .*; rebuilding it"):
        ocp = TrackingOcp(OcpConfig(**SMALL))
    assert ocp.compiled and lib.read_bytes() != garbage


def test_a_folder_others_can_write_is_refused_for_a_private_one(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv(codegen.CACHE_ENV, str(shared))
    monkeypatch.setattr(codegen, "fallback_dir", lambda: tmp_path / "private")
    with pytest.warns(RuntimeWarning, match=r"refused \(group or others can write it \(mode 0777\)\)"):
        ocp = TrackingOcp(OcpConfig(**SMALL))
    assert ocp.compiled and not list(shared.glob("*.so"))
    assert len(list((tmp_path / "private").glob("*.so"))) == 1
    assert (tmp_path / "private").stat().st_mode & 0o777 == 0o700


def test_when_the_fallback_is_not_private_either_the_nmpc_runs_uncompiled(tmp_path, monkeypatch):
    for name in ("shared", "private"):
        (tmp_path / name).mkdir()
        (tmp_path / name).chmod(0o777)
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path / "shared"))
    monkeypatch.setattr(codegen, "fallback_dir", lambda: tmp_path / "private")
    ocp = TrackingOcp(OcpConfig(**SMALL))
    assert not ocp.compiled and "is refused" in ocp.codegen_error


RACE = textwrap.dedent("""
    import os, sys, time
    from pathlib import Path
    from components.control.nmpc_ocp import OcpConfig, TrackingOcp
    barrier = Path(sys.argv[1])
    (barrier / str(os.getpid())).touch()          # ready; start when both are
    while len(list(barrier.iterdir())) < 2:
        time.sleep(0.001)
    ocp = TrackingOcp(OcpConfig(N=6, Q=(250.0, 250.0, 5.0e4), P=(250.0, 250.0, 5.0e4)))
    print("compiled" if ocp.compiled else "not compiled: " + str(ocp.codegen_error))
""")


def test_two_processes_building_the_same_library_at_once(cache, tmp_path):
    script = tmp_path / "race.py"
    script.write_text(RACE)
    barrier = tmp_path / "barrier"
    barrier.mkdir()
    # a rebuild would warn: as an error, it fails the process (neither may see a bad library)
    env = {**os.environ, codegen.CACHE_ENV: str(cache), "PYTHONWARNINGS": "error::RuntimeWarning"}
    procs = [subprocess.Popen([sys.executable, str(script), str(barrier)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
        assert out.strip() == "compiled", (out, err)
    lib = only_library(cache)
    assert codegen.verify(lib, json.loads(lib.with_suffix(".json").read_text())["key"]) is None
    assert not list(cache.glob(".*")), "no temporary files are left in the cache"
