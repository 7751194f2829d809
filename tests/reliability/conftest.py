"""Fixtures of the reliability tests (docs/reliability.md): the probe FMU of the master's
tests, and the project's FMUs built once into a session folder."""
import os
import shutil
import subprocess
import uuid
from pathlib import Path

import pytest

from components.fmi import build
from tests.orchestrator.conftest import SOURCES

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def probe(tmp_path_factory):
    return str(build.build("Probe", tmp_path_factory.mktemp("probe_fmu"), SOURCES))


@pytest.fixture(scope="session")
def fmu_dir(project_fmu_dir):
    """The project's FMUs (the subprocess runs use them with --fmu-dir)."""
    return project_fmu_dir


def _can_mount() -> bool:
    return os.geteuid() == 0 and shutil.which("mount") is not None


@pytest.fixture
def tmpfs(tmp_path):
    """mount(size, read_only=False) -> a fresh tmpfs folder; unmounted at the end. Skips
    the test when mounting is not possible here (not root, or no mount permission)."""
    mounted = []

    def mount(size: str, read_only: bool = False) -> Path:
        if not _can_mount():
            pytest.skip("mounting a tmpfs needs root")
        point = tmp_path / f"tmpfs-{uuid.uuid4().hex[:8]}"
        point.mkdir()
        opts = f"size={size}" + (",ro" if read_only else "")
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(point)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
        mounted.append(point)
        return point

    yield mount
    for point in reversed(mounted):
        subprocess.run(["umount", "-l", str(point)], capture_output=True)
