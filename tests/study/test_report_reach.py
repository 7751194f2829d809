"""The report says what it rests on: a subset run (fewer controllers, cases or seeds than
the study file) says so in its title, fewer than 5 seeds gives a visible warning, and the
error bars of quantities that cannot be negative stop at zero. Synthetic study folders (no
simulation): the runs' summaries carry chosen metrics."""
import json
import math

import numpy as np
import pytest
from scipy import stats

from orchestrator.study import figures, report

FILE_TABLE = {"cases": ["W1", "W2", "W3"], "seeds": 30,
              "controllers": {"cpd": "cpd_{case}.toml", "ff": "ff_{case}.toml", "nmpc": "nmpc_{case}.toml"}}


# A few rows of a time series (pose, reference, wave elevation) for the trajectory figures.
TIMESERIES = "time,vehicle.eta.x,vehicle.eta.depth,vehicle.eta.theta,reference.x_ref.x,reference.x_ref.depth," \
             "reference.x_ref.theta,waves.zeta_vehicle.value\n" + "".join(
                 f"{t:g},{50 + 0.1 * t:g},8.05,0.01,{50 + 0.1 * t:g},8,0,0.2\n" for t in range(40, 61))


def _summary(rmse: float) -> dict:
    dof = {"rmse": rmse, "max_error": 2 * rmse}
    return {"status": "ok", "experiment": {"start": 0.0, "stop": 60.0, "step": 0.1, "warmup": 42.0},
            "metrics": {"surge": dof, "heave": dof, "pitch": dof, "power": {"mean_W": 100.0 + rmse}},
            "outcome": "completed", "events": []}


def study_folder(folder, controllers, cases, seeds, rmse=lambda c, k, i: 0.1 + 0.2 * i):
    """A study folder as the study command writes it, with one summary.json per run."""
    runs = []
    for c in controllers:
        for k in cases:
            for i in range(seeds):
                key = f"{c}_{k}_seed{i}"
                (folder / "runs" / key).mkdir(parents=True)
                (folder / "runs" / key / "summary.json").write_text(json.dumps(_summary(rmse(c, k, i))))
                (folder / "runs" / key / "timeseries.csv").write_text(TIMESERIES)
                runs.append({"key": key, "controller": c, "case": k, "seed_index": i, "sea_seed": 1 + i,
                             "noise_seed": 2 + i, "folder": f"runs/{key}", "status": "ok", "message": "",
                             "wall_s": 1.0})
    manifest = {"name": "paper", "description": "", "study": FILE_TABLE, "cases": list(cases), "seeds": seeds,
                "wave_seed": 1, "noise_seed": 2, "workers": 2,
                "controllers": {c: {"scenario": f"{c}_{{case}}.toml", "label": c.upper()} for c in controllers},
                "compare": [], "figures": {}, "wall_s": 10.0, "runs": runs}
    (folder / "study.json").write_text(json.dumps(manifest))
    return folder


def _draw(folder, monkeypatch, *names):
    """Draw some of the report's figures of ``folder``; name -> the Figure (not saved)."""
    drawn = {}

    def save(fig, path):
        drawn[path.stem] = fig
        return path

    monkeypatch.setattr(figures, "_save", save)
    manifest, runs = report.load_runs(folder)
    analysis = report.analyse(manifest, runs)
    for name in names:
        if name == "trajectory":
            figures.trajectory(folder, manifest, runs, "W1")
        else:
            getattr(figures, name)(folder, manifest, analysis)
    return drawn


def test_a_subset_run_says_so_in_its_title_and_warns_about_few_seeds(tmp_path, monkeypatch):
    folder = study_folder(tmp_path, ["cpd", "ff"], ["W1"], 2)
    report.write_report(folder, figures=False)
    text = (folder / "report.md").read_text()
    title = text.splitlines()[0]
    assert title == "# Study paper (subset: controllers cpd, ff of cpd, ff, nmpc; cases W1 of W1, W2, W3; " \
                    "2 of 30 seeds)"
    warning = next(line for line in text.splitlines() if line.startswith("> **Warning:**"))
    assert "only 2 seeds" in warning and "wide" in warning
    assert f"{stats.t.ppf(0.975, 1):.3g} standard errors" in warning     # 12.7
    doc = json.loads((folder / "report.json").read_text())
    assert doc["subset"] == "controllers cpd, ff of cpd, ff, nmpc; cases W1 of W1, W2, W3; 2 of 30 seeds"
    assert doc["warnings"] == [warning.removeprefix("> **Warning:** ")]
    drawn = _draw(folder, monkeypatch, "trajectory", "tracking_bars")
    for name, fig in drawn.items():
        sup = fig._suptitle.get_text()
        assert "subset: controllers cpd, ff of cpd, ff, nmpc" in sup and "intervals are wide" in sup, name


def test_the_whole_study_has_a_plain_title_and_no_warning(tmp_path):
    table = dict(FILE_TABLE, seeds=5)
    folder = study_folder(tmp_path, ["cpd", "ff", "nmpc"], ["W1", "W2", "W3"], 5)
    manifest = json.loads((folder / "study.json").read_text())
    manifest["study"] = table
    (folder / "study.json").write_text(json.dumps(manifest))
    report.write_report(folder, figures=False)
    text = (folder / "report.md").read_text()
    assert text.splitlines()[0] == "# Study paper"
    assert "Warning" not in text
    # more seeds than the file is not a subset either
    manifest["seeds"], manifest["study"] = 5, dict(table, seeds=3)
    assert report.subset_note(manifest) is None


def test_error_bars_of_non_negative_quantities_stop_at_zero(tmp_path, monkeypatch):
    """Two seeds of RMSE 0.1 and 0.5: mean 0.3, half-width t(0.975, 1) 0.2 sqrt(2) / sqrt(2)
    = 2.54, so mean - half = -2.2; the drawn bar spans [0, 2.84]."""
    folder = study_folder(tmp_path, ["cpd"], ["W1"], 2, rmse=lambda c, k, i: 0.1 + 0.4 * i)
    drawn = _draw(folder, monkeypatch, "tracking_bars")
    x = np.array([0.1, 0.5])
    mean, half = x.mean(), stats.t.ppf(0.975, 1) * x.std(ddof=1) / math.sqrt(2)
    assert mean - half < 0
    ax = drawn["tracking_bars"].axes[0]          # (a) surge RMSE
    (bars,) = [c for c in ax.containers if hasattr(c, "lines") and c.lines[2]]
    segment = bars.lines[2][0].get_segments()[0]
    low, high = sorted(segment[:, 1])
    assert low == pytest.approx(0.0, abs=1e-12)
    assert high == pytest.approx(mean + half, rel=1e-12)


def test_nonnegative_errors_keep_intervals_above_zero_as_they_are():
    errs = figures.nonnegative_errors([5.0, 0.3, math.nan], [1.0, 2.0, 0.0])
    assert errs.tolist() == [[1.0, 0.3, 0.0], [1.0, 2.0, 0.0]]
