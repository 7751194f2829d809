"""The project's FMUs for the study tests: the session's (tests/conftest.py)."""
import pytest


@pytest.fixture(scope="session")
def study_fmu_dir(project_fmu_dir):
    return project_fmu_dir
