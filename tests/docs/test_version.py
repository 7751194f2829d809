"""One version: pyproject.toml takes it from ``components.__version__`` (which the FMUs' model
descriptions carry, tests/fmi/test_packaging.py), the installed distribution reports it, and
the changelog has its section."""
from __future__ import annotations

import re
import tomllib
from importlib import metadata

import pytest
from packaging.version import Version

import components

from .pages import ROOT


def test_pyproject_takes_the_version_from_the_package():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "components.__version__"}
    assert str(Version(components.__version__)) == components.__version__   # PEP 440, normalised


def test_the_installed_distribution_has_the_packages_version():
    try:
        installed = metadata.version("wave-preview-nmpc")
    except metadata.PackageNotFoundError:
        pytest.skip("wave-preview-nmpc is not installed (pip install -e .)")
    assert installed == components.__version__, "reinstall (pip install -e .) after changing the version"


def test_the_changelog_has_a_section_for_the_version():
    headings = re.findall(r"^## (.+)$", (ROOT / "CHANGELOG.md").read_text(), re.M)
    version = Version(components.__version__)
    if version.is_devrelease:    # between releases: the changes go under "Unreleased"
        assert headings[0] == "Unreleased"
        released = [Version(h.split()[0]) for h in headings[1:]]
        assert all(v < version for v in released), "a released version at or above the development version"
    else:
        assert re.fullmatch(rf"{re.escape(str(version))} - \d{{4}}-\d{{2}}-\d{{2}}", headings[0]), headings[0]
