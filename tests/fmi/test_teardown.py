"""components/fmi/teardown.py: the exit protection registers each pythonfmu library a bounded
number of times, however many instances come and go (the exit itself is tested in the hosts:
tests/hosts, tests/checker, the isolated host of every FMU contract)."""
from pathlib import Path

from components.fmi import teardown

from .harness import FmuCase, Instance, built
from components.fmi import build as fmi_build


def test_a_library_is_registered_again_only_after_other_libraries_were_loaded():
    fmu = built(FmuCase("Reference"), fmi_build.default_fmu_dir())
    Instance(fmu, "pin", {}).close()         # loads (and the FMU pins) a pythonfmu library
    libraries = teardown.pythonfmu_libraries()
    # the wrapper behind the resource-URI layer (components/fmi/resource_uri.c), or the FMU's
    # own binary when it was built without that layer (no C compiler)
    binaries = Path(Instance._extracted[str(fmu)], "binaries", "linux64")
    assert {str(binaries / fmi_build.WRAPPER), str(binaries / "Reference.so")} & set(libraries), sorted(libraries)
    teardown.protect_exit()
    assert teardown.protect_exit() == 0      # nothing new loaded: no new registration
    for _ in range(3):
        Instance(fmu, "again", {}).close()
    assert teardown.protect_exit() == 0
