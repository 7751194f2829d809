"""Where the package's own scenarios are, and how a scenario named on the command line is found.

The scenarios and studies of ``scenarios/`` are installed with the package (as the top-level
package ``scenarios``, beside ``components`` and ``orchestrator``), so that the documented
commands work from any folder with an installed copy as they do from a checkout's root:
``python -m orchestrator run scenarios/cpd_W1.toml`` and ``python -m orchestrator run cpd_W1``
run the package's ``cpd_W1.toml`` when no such file is in the current folder. A file that exists
where the command names it always wins. (Built FMUs go to ``fmus/`` of the checkout, or of the
current folder for an installed copy: ``components.fmi.build.default_fmu_dir``.)
"""
from __future__ import annotations

from pathlib import Path


def package_scenarios() -> Path:
    """The package's own scenario folder: the checkout's ``scenarios/``, or the installed copy."""
    import components

    return Path(components.__file__).resolve().parent.parent / "scenarios"


def scenario_file(text: str) -> Path:
    """The scenario, study or SSP file a command names: the path as given when it exists;
    else, for a bare name (``cpd_W1``, ``paper.toml``) or a relative path under ``scenarios/``
    (``scenarios/cpd_W1.toml``), the package's own file of that name when there is one; else
    the path as given (the command then says that it is missing)."""
    path = Path(text)
    if path.exists() or path.is_absolute():
        return path
    own = package_scenarios()
    if len(path.parts) == 1:
        candidate = own / (path.name if path.suffix else f"{path.name}.toml")
    elif path.parts[0] == "scenarios":
        candidate = own.joinpath(*path.parts[1:])
    else:
        return path
    return candidate if candidate.is_file() else path
