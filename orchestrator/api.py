"""The Python API: load a scenario, override its keys, run it, and get the time series and the
metrics back as numpy arrays. It does what ``python -m orchestrator run SCENARIO --set KEY=VALUE``
does, with the same checks and the same results folder (``timeseries.csv``, ``summary.json``).

Examples:
    A short C-PD run at 12 m depth (the mission starts at once: no wave record is needed
    without a predictor):

    >>> import tempfile
    >>> from orchestrator import api
    >>> scenario = api.load("scenarios/cpd_W1.toml", {"mission.depth": 12.0, "experiment.warmup": 0.0,
    ...                                               "experiment.stop": 2.0})
    >>> result = api.run(scenario, out_dir=tempfile.mkdtemp())
    >>> result.status, result.outcome
    ('ok', 'completed')
    >>> result.time[:3]
    array([0. , 0.1, 0.2])
    >>> result["vehicle.eta"].shape          # a port: its variables as columns (x, depth, theta)
    (21, 3)
    >>> float(result["vehicle.eta.depth"][0])
    12.0
    >>> result.rmse.shape                    # surge, heave, pitch over the mission window
    (3,)
    >>> result.overrides["mission.depth"]
    12.0

    A finished run's folder reads back the same way, e.g. to compare two controllers:
    ``api.read("results/ff_W1").rmse``.

Overrides are given as a mapping ``{"mission.depth": 12.0}`` or as ``"KEY=VALUE"`` strings,
exactly as ``--set`` takes them (:mod:`orchestrator.overrides`); a bad one raises
:class:`orchestrator.scenario.ScenarioError` naming the key before any FMU is loaded.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Union

import numpy as np

from . import overrides as overrides_mod
from . import scenario as scenario_mod
from .scenario import Scenario, ScenarioError

__all__ = ["Result", "Scenario", "ScenarioError", "load", "override", "read", "run"]

DOFS = ("surge", "heave", "pitch")


def load(path: Union[str, Path], overrides: Optional[overrides_mod.Overrides] = None) -> Scenario:
    """Read and check a scenario file, with ``overrides`` applied.

    Args:
        path: the scenario's TOML file.
        overrides: scenario keys to set, ``{"sea.state": "W2", "mission.depth": 12.0}`` or
            ``["sea.state=W2", "mission.depth=12"]``.

    Returns:
        The checked :class:`~orchestrator.scenario.Scenario`.

    Raises:
        ScenarioError: the file or an override does not follow the format (the message names
            the key).
    """
    return override(scenario_mod.load(path), overrides or {})


override = overrides_mod.override


@dataclass
class Result:
    """A run's results, read from its folder (:func:`run`, :func:`read`).

    Attributes:
        out_dir: the results folder.
        summary: ``summary.json`` as a dict (status, metrics, outcome, events, notes, ...).
        names: the recorded variables, ``"<instance>.<variable>"``, in column order.
        time: the communication points t_k, shape (n,).
        data: the recorded values, shape (n, len(names)).
    """

    out_dir: Path
    summary: Dict[str, Any]
    names: List[str] = field(default_factory=list)
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    data: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def __getitem__(self, name: str) -> np.ndarray:
        """One variable's values, shape (n,); or a port's (``"vehicle.eta"``: every variable
        ``vehicle.eta.*`` / ``vehicle.eta[...]``), shape (n, k), in recorded order."""
        if name in self.names:
            return self.data[:, self.names.index(name)]
        cols = [i for i, n in enumerate(self.names) if n.startswith(name + ".") or n.startswith(name + "[")]
        if not cols:
            raise KeyError(f"{name!r} was not recorded; recorded: {self.names}")
        return self.data[:, cols]

    @property
    def status(self) -> str:
        """"ok", "failed" or "interrupted"."""
        return self.summary.get("status", "")

    @property
    def message(self) -> str:
        return self.summary.get("message", "")

    @property
    def metrics(self) -> Dict[str, Any]:
        """The summary's metrics (RMSE, maximum error, power, loss of control, solver)."""
        return self.summary.get("metrics") or {}

    def _per_dof(self, key: str) -> Optional[np.ndarray]:
        m = self.metrics
        return np.array([m[d][key] for d in DOFS]) if all(d in m for d in DOFS) else None

    @property
    def rmse(self) -> Optional[np.ndarray]:
        """RMSE of the true pose against the reference over the mission window: surge (m),
        heave (m), pitch (rad); None without tracking metrics."""
        return self._per_dof("rmse")

    @property
    def max_error(self) -> Optional[np.ndarray]:
        """Maximum absolute error over the mission window: surge (m), heave (m), pitch (rad)."""
        return self._per_dof("max_error")

    @property
    def outcome(self) -> Optional[str]:
        """"completed", or the first event: "tumble" or "breach" (orchestrator.outcome)."""
        return self.summary.get("outcome")

    @property
    def events(self) -> List[Dict[str, Any]]:
        return self.summary.get("events") or []

    @property
    def notes(self) -> List[str]:
        return self.summary.get("notes") or []

    @property
    def overrides(self) -> Dict[str, Any]:
        """The scenario keys the run overrode (``--set``, :func:`override`)."""
        return self.summary.get("overrides") or {}


def read(out_dir: Union[str, Path]) -> Result:
    """The results of a run's folder (written by :func:`run` or ``python -m orchestrator run``)."""
    out_dir = Path(out_dir)
    summary = json.loads((out_dir / "summary.json").read_text())
    series = out_dir / (summary.get("files") or {}).get("timeseries", "timeseries.csv")
    if not series.is_file():
        return Result(out_dir, summary)
    with open(series) as f:
        names = f.readline().strip().split(",")[1:]
    values = np.loadtxt(series, delimiter=",", skiprows=1, ndmin=2)
    if values.size == 0:
        values = np.zeros((0, len(names) + 1))
    return Result(out_dir, summary, names, values[:, 0].copy(), values[:, 1:].copy())


def run(scenario: Union[Scenario, str, Path], out_dir: Union[str, Path, None] = None, *,
        overrides: Optional[overrides_mod.Overrides] = None, algorithm: Optional[str] = None,
        figures: bool = False, quiet: bool = True, fmu_dir: Union[str, Path, None] = None) -> Result:
    """Co-simulate a scenario and return its results.

    Args:
        scenario: a :class:`~orchestrator.scenario.Scenario` (from :func:`load`) or the path
            of its file.
        out_dir: the results folder (default ``results/<scenario name>/``, as the command
            line's).
        overrides: scenario keys to set first (as in :func:`load`).
        algorithm: "gauss-seidel" (default: the scenario's) or "jacobi".
        figures: also write ``trajectory.png`` and ``errors.png``.
        quiet: no progress bar and no build messages.
        fmu_dir: where the FMUs are built (default ``fmus/``).

    Returns:
        The :class:`Result`, also when the run failed or was interrupted (``status`` says
        so; what was recorded up to then is in it).

    Raises:
        ScenarioError: a scenario or results-folder error, before any FMU is instantiated.
    """
    from .run import run as run_scenario

    if not isinstance(scenario, Scenario):
        scenario = scenario_mod.load(scenario)
    scenario = override(scenario, overrides or {})
    outcome = run_scenario(scenario, out_dir=out_dir, algorithm=algorithm, quiet=quiet, figures=figures,
                           fmu_dir=fmu_dir, log=None if quiet else print)
    return read(outcome.out_dir)
