"""What an FMU archive carries: requirements as loose as the project's own, deflated entries,
the package under its build's name with no import of ``components`` left."""
from __future__ import annotations

import ast
import tomllib
import zipfile
from pathlib import Path

import pytest

from components.fmi import build as fmi_build

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def fmus():
    return fmi_build.ensure_built(log=None)


def test_requirements_are_the_projects_own_dependency_specifiers(fmus):
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    wanted = [d for d in declared if d.split(">")[0].split("=")[0].strip() in fmi_build.REQUIREMENTS]
    assert len(wanted) == len(fmi_build.REQUIREMENTS)
    for path in fmus.values():
        text = zipfile.ZipFile(path).read("resources/requirements.txt").decode()
        assert sorted(text.split()) == sorted(d.replace(" ", "") for d in wanted), path.name


def test_archives_are_deflated(fmus):
    for path in fmus.values():
        with zipfile.ZipFile(path) as z:
            big = [i for i in z.infolist() if i.file_size > 1024]
            assert big and all(i.compress_type == zipfile.ZIP_DEFLATED for i in big), path.name
            assert sum(i.compress_size for i in big) < 0.6 * sum(i.file_size for i in big)


def test_the_bundled_package_imports_only_itself(fmus):
    for path in fmus.values():
        package = fmi_build.bundle_name(fmi_build.source_hash(fmi_build.discover()[path.stem]))
        with zipfile.ZipFile(path) as z:
            entry = z.read("resources/slavemodule.txt").decode().strip()
            sources = {n: z.read(n).decode() for n in z.namelist()
                       if n.endswith(".py") and (n.startswith(f"resources/{package}/") or n == f"resources/{entry}.py")}
        assert f"resources/{entry}.py" in sources and f"resources/{package}/fmi/adapter.py" in sources
        for name, text in sources.items():
            for node in ast.walk(ast.parse(text)):
                mods = ([node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else
                        [a.name for a in node.names] if isinstance(node, ast.Import) else [])
                assert not any(m.split(".")[0] == "components" for m in mods), f"{path.name}: {name}"


@pytest.mark.parametrize("source, expected", [
    ("from components.fmi.adapter import Port\n", "from pkg.fmi.adapter import Port\n"),
    ("from components import checks\n", "from pkg import checks\n"),
    ("import components\n", "import pkg as components\n"),
    ("def f():\n    from components.waves import loads\n", "def f():\n    from pkg.waves import loads\n"),
    ("x = 'from components.a import b'\n", "x = 'from components.a import b'\n"),
    ("import componentsx\n", "import componentsx\n"),
])
def test_rewrite_imports(source, expected):
    assert fmi_build.rewrite_imports(source, "pkg") == expected


def test_a_dotted_import_of_the_package_is_refused():
    with pytest.raises(ValueError, match="instead of 'import components.waves'"):
        fmi_build.rewrite_imports("import components.waves\n", "pkg")


CHILD = """
import sys, zipfile
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
loaded, dest = Path(sys.argv[1]), Path(sys.argv[2])
md = read_model_description(str(loaded))
fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(loaded)), modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="first")
fmu.instantiate()
import pythonfmu
print("pythonfmu:", pythonfmu.__file__)
from components.fmi import build
out = build.build("Reference", dest)
print("binaries:", any(n.startswith("binaries/") for n in zipfile.ZipFile(out).namelist()))
"""


def test_a_build_after_a_loaded_fmu_is_made_in_a_fresh_process(tmp_path):
    """A process that instantiated a pythonfmu FMU before importing the build (a notebook that
    tried an FMU with FMPy, then runs a scenario whose FMUs are stale) imports the FMU's
    bundled pythonfmu, which has no binaries: the build is made in a fresh process and the
    FMU has its binaries."""
    import os
    import subprocess
    import sys
    loaded = fmi_build.ensure_built(["Vehicle"], log=None)["Vehicle"]
    proc = subprocess.run([sys.executable, "-c", CHILD, str(loaded), str(tmp_path)], cwd=tmp_path,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "/resources/pythonfmu/" in proc.stdout      # the bundled copy was the one imported
    assert "binaries: True" in proc.stdout
    assert fmi_build.is_current(tmp_path / "Reference.fmu")


def test_every_fmu_carries_the_package_version(fmus):
    from fmpy import read_model_description

    import components
    for path in fmus.values():
        assert read_model_description(str(path)).version == components.__version__, path.name
