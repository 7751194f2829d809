"""components/fmi/teardown.py: the exit protection registers each pythonfmu library a bounded
number of times, however many instances come and go (the exit itself is tested in the hosts:
tests/hosts, tests/checker, the isolated host of every FMU contract)."""
from components.fmi import teardown

from .harness import FmuCase, Instance, built
from components.fmi import build as fmi_build


def test_a_library_is_registered_again_only_after_other_libraries_were_loaded():
    fmu = built(FmuCase("Reference"), fmi_build.default_fmu_dir())
    Instance(fmu, "pin", {}).close()         # loads (and the FMU pins) a pythonfmu library
    libraries = teardown.pythonfmu_libraries()
    assert any(p.endswith("Reference.so") for p in libraries), sorted(libraries)
    teardown.protect_exit()
    assert teardown.protect_exit() == 0      # nothing new loaded: no new registration
    for _ in range(3):
        Instance(fmu, "again", {}).close()
    assert teardown.protect_exit() == 0
