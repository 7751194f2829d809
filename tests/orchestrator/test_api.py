"""The Python API (orchestrator.api): its docstring's example runs as written (from the
repository's root), and what it hands back is the run's folder read as arrays."""
import doctest
from pathlib import Path

import numpy as np
import pytest

from orchestrator import api

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_docstring_example_runs(monkeypatch):
    monkeypatch.chdir(ROOT)
    result = doctest.testmod(api, optionflags=doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert result.attempted >= 9 and result.failed == 0


@pytest.mark.slow
def test_the_arrays_are_the_time_series_file(tmp_path):
    result = api.run(ROOT / "scenarios" / "cpd_W1.toml", tmp_path,
                     overrides=["experiment.warmup=0", "experiment.stop=1"])
    with open(tmp_path / "timeseries.csv") as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1)
    assert result.names == header[1:]
    np.testing.assert_array_equal(result.time, data[:, 0])
    np.testing.assert_array_equal(result["controller.mu"], data[:, [header.index(f"controller.mu.{d}")
                                                                     for d in ("surge", "heave", "pitch")]])
    m = result.metrics
    np.testing.assert_array_equal(result.rmse, [m["surge"]["rmse"], m["heave"]["rmse"], m["pitch"]["rmse"]])
    np.testing.assert_array_equal(result.max_error, [m[d]["max_error"] for d in ("surge", "heave", "pitch")])
    assert api.read(tmp_path).summary == result.summary
    with pytest.raises(KeyError, match="'vehicle.nope' was not recorded"):
        result["vehicle.nope"]


def test_a_bad_override_raises_before_anything_runs(tmp_path):
    with pytest.raises(api.ScenarioError, match=r"mission.side must be > 0, got -1.0 \(from --set mission.side=-1\)"):
        api.run(ROOT / "scenarios" / "cpd_W1.toml", tmp_path / "out", overrides={"mission.side": -1})
    assert not (tmp_path / "out").exists()
