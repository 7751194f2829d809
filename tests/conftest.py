"""Session-wide test configuration.

The session loads hundreds of pythonfmu FMU instances and exits normally: the FMUs' own
teardown (components/fmi/teardown.py) makes that safe, so a crash at exit is a finding."""

import pytest

PROJECT_FMUS = ("WaveField", "Vehicle", "EKF", "DSWP", "Reference", "CPD", "FF", "NMPC")


@pytest.fixture(scope="session")
def project_fmu_dir():
    """The project's eight FMUs in the checkout's fmus/ folder, built once if missing or stale
    (free when a developer's fmus/ is current): the folder, for --fmu-dir."""
    from components.fmi import build

    paths = build.ensure_built(PROJECT_FMUS, log=None)
    return paths["DSWP"].parent
