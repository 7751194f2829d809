"""Each FMU carries the package modules its script imports, and is rebuilt only when they (or
its script, or the build recipe) change (components/fmi/build.py, "What an FMU carries").

The hash tests work on a copy of the package, edited as a developer would; the build test
runs ``python -m fmus build`` on such a copy in a fresh process, with the copy's FMUs current."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from components.fmi import build as fmi_build

ROOT = Path(__file__).resolve().parents[2]
OURS = ("CPD", "DSWP", "EKF", "FF", "NMPC", "Reference", "Vehicle", "WaveField")

NEW_CONTROLLER = '''"""A proportional controller (a test of the selective build)."""
from components.control import cpd
from components.control.cpd_fmu import ESTIMATE, REFERENCE
from components.fmi.adapter import DOF_LABELS, ComponentSlave, Port


class POnly(ComponentSlave):
    description = "C-PD without its derivative term"
    PARAMETERS = ()
    INPUTS = (ESTIMATE, REFERENCE)
    OUTPUTS = (Port("mu", DOF_LABELS, "1", "generalised control", depends_on=("x_hat", "x_ref")),)

    @staticmethod
    def build(p):
        return cpd.CascadedPD(Kd=(0.0, 0.0, 0.0))
'''


def package_copy(tmp_path: Path) -> Path:
    dest = tmp_path / "components"
    shutil.copytree(fmi_build.PACKAGE_DIR, dest, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


def hashes(package_dir: Path) -> dict:
    return {n: fmi_build.source_hash(s, package_dir) for n, s in fmi_build.discover(package_dir).items()}


def changed(before: dict, after: dict) -> set:
    return {n for n in after if before.get(n) != after[n]}


def test_a_copy_of_the_package_hashes_as_the_package(tmp_path):
    assert hashes(package_copy(tmp_path)) == hashes(fmi_build.PACKAGE_DIR)


def test_adding_a_controller_changes_no_other_fmu(tmp_path):
    pkg = package_copy(tmp_path)
    before = hashes(pkg)
    (pkg / "control" / "ponly_fmu.py").write_text(NEW_CONTROLLER)
    after = hashes(pkg)
    assert set(after) == set(OURS) | {"POnly"}
    assert changed(before, after) == {"POnly"}


@pytest.mark.parametrize("edit, expected", [
    ("reference/square.py", {"Reference"}),
    ("control/cpd.py", {"CPD", "FF", "NMPC"}),              # FF and the NMPC's fallback contain C-PD
    ("control/nmpc_ocp.py", {"NMPC"}),
    ("dswp/predictor.py", {"DSWP"}),
    ("estimation/ekf.py", {"EKF"}),
    ("fmi/adapter.py", set(OURS)),
    ("data/buoy_spectra.csv", set(OURS) - {"Reference"}),   # read by waves/spectrum.py
])
def test_an_edit_changes_exactly_the_fmus_that_contain_it(tmp_path, edit, expected):
    pkg = package_copy(tmp_path)
    before = hashes(pkg)
    with open(pkg / edit, "a") as f:
        f.write("\n" if edit.endswith(".csv") else "\n# edited\n")
    assert changed(before, hashes(pkg)) == expected


def test_a_module_outside_every_fmu_changes_none(tmp_path):
    pkg = package_copy(tmp_path)
    before = hashes(pkg)
    with open(pkg / "control" / "nmpc_loop.py", "a") as f:     # the in-process NMPC loop of the tests
        f.write("\n# edited\n")
    (pkg / "control" / "notes.txt").write_text("not named by any module\n")
    assert changed(before, hashes(pkg)) == set()


def test_an_fmu_carries_what_its_script_imports_and_no_more(tmp_path):
    src = fmi_build.discover()["Reference"]
    files = {f.relative_to(fmi_build.PACKAGE_DIR).as_posix() for f in fmi_build.bundled_files(src)}
    assert {"reference/square.py", "reference/__init__.py", "fmi/adapter.py", "fmi/teardown.py",
            "caches.py", "checks.py", "component.py", "__init__.py", "fmi/__init__.py"} == files
    built = fmi_build.ensure_built(["Reference"], log=None)["Reference"]
    package = fmi_build.bundle_name(fmi_build.source_hash(src))
    with zipfile.ZipFile(built) as z:
        inside = {n[len(f"resources/{package}/"):] for n in z.namelist() if n.startswith(f"resources/{package}/")}
    assert inside == files


def test_an_import_of_a_missing_module_is_refused(tmp_path):
    script = tmp_path / "broken_fmu.py"
    script.write_text("from components.control import no_such_module\n")
    # 'from package import name' of a name that is not a module is an attribute: allowed
    fmi_build.bundled_files(fmi_build.FmuSource("Broken", script))
    script.write_text("from components.no_such_package.x import y\n")
    with pytest.raises(ValueError, match="imports components.no_such_package.x, which is not a module"):
        fmi_build.bundled_files(fmi_build.FmuSource("Broken", script))


@pytest.mark.slow
def test_fmus_build_after_adding_a_controller_builds_that_fmu_alone(tmp_path):
    """``python -m fmus build`` in a checkout whose FMUs are current: after a controller is
    added under components/control/, it builds that one FMU and leaves the eight others."""
    checkout = tmp_path / "checkout"
    checkout.mkdir()
    package_copy(checkout)
    shutil.copytree(ROOT / "fmus", checkout / "fmus", ignore=shutil.ignore_patterns("*.fmu", "__pycache__"))
    out = tmp_path / "built"
    out.mkdir()
    for name, path in fmi_build.ensure_built(OURS, log=None).items():
        shutil.copyfile(path, out / path.name)
    (checkout / "components" / "control" / "ponly_fmu.py").write_text(NEW_CONTROLLER)
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("*.fmu")}
    env = dict(os.environ, PYTHONPATH=str(checkout), WAVE_NMPC_FMU_DIR=str(out))
    proc = subprocess.run([sys.executable, "-m", "fmus", "build"], cwd=checkout, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.splitlines() == [f"building {out / 'POnly.fmu'}"]
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.fmu") if p.name in stamps} == stamps
    with zipfile.ZipFile(out / "POnly.fmu") as z:
        assert any(n.endswith("/control/cpd.py") for n in z.namelist())
        assert not any(n.endswith(("/control/nmpc.py", "/dswp/predictor.py")) for n in z.namelist())
