"""Test FMUs for the master, built once per session: the toy accumulator of tests/support, the
probe of this folder and (on its own, for the tests that need it) the flags FMU."""
from pathlib import Path

import pytest

from components.fmi import build

HERE = Path(__file__).resolve().parent
SOURCES = {
    "Toy": build.FmuSource("Toy", HERE.parent / "support" / "toy_fmu.py"),
    "Probe": build.FmuSource("Probe", HERE / "probe_fmu.py"),
}


@pytest.fixture(scope="session")
def toy_fmus(tmp_path_factory):
    """name -> path of the built test FMUs (Toy, Probe)."""
    dest = tmp_path_factory.mktemp("toy_fmus")
    return {name: build.build(name, dest, SOURCES) for name in SOURCES}


@pytest.fixture(scope="session")
def flags_fmu(tmp_path_factory):
    """The path of the built test FMU with Boolean and Integer ports (flags_fmu.py)."""
    source = {"Flags": build.FmuSource("Flags", HERE / "flags_fmu.py")}
    return build.build("Flags", tmp_path_factory.mktemp("flags_fmu"), source)
