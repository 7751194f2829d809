"""``plot``, ``compare`` and ``run --record`` on real runs (FF and C-PD in W1, a 40 s DSWP
record, a 42 s warm-up and a 12 s mission), run once for the module: the run command's
figures are the plot command's, byte for byte; the preview figure's lines are the recorded
rows by a second reading of the CSV; compare's numbers are recomputed from the time series
(RMSE and maximum error from the columns, power from the T200 datasheet and the thruster
layout); recording more columns leaves the others' values as they were."""
import copy
import csv
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from orchestrator import cli, compare, figures, plot, scenario as sc
from orchestrator.run import run
from tests.support import independent as support

pytestmark = pytest.mark.slow

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
WARMUP, STOP = 42.0, 54.0
EXTRA = ("dswp.tau_pred[10]", "dswp.tau_pred[20]", "dswp.zeta_pred[10]", "dswp.zeta_pred[20]")


def short(name: str) -> sc.Scenario:
    data = copy.deepcopy(tomllib.loads((SCENARIOS / f"{name}.toml").read_text()))
    data["experiment"].update(stop=STOP, warmup=WARMUP)
    if "dswp" in data["fmus"]:
        data["fmus"]["dswp"].setdefault("parameters", {})["record_length"] = 40.0
    return sc.parse(data, default_name=name, base_dir=SCENARIOS)


@pytest.fixture(scope="module")
def runs(tmp_path_factory, project_fmu_dir):
    out = tmp_path_factory.mktemp("runs")
    ff, cpd = short("ff_W1"), short("cpd_W1")
    done = {"ff": run(ff, out / "ff", fmu_dir=project_fmu_dir, log=None, figures=False),
            "ff_record": run(plot.with_record(ff, EXTRA), out / "ff_record", fmu_dir=project_fmu_dir, log=None),
            "cpd": run(cpd, out / "cpd", fmu_dir=project_fmu_dir, log=None, figures=False)}
    assert all(o.ok for o in done.values()), {k: o.result.message for k, o in done.items()}
    return {k: o.out_dir for k, o in done.items()}


def read(path: Path):
    """The CSV by the csv module: name -> column (a second reading, beside numpy's)."""
    with open(path) as f:
        rows = list(csv.reader(f))
    return {h: np.array([float(r[i]) for r in rows[1:]]) for i, h in enumerate(rows[0])}


def test_recording_more_columns_leaves_every_other_column_as_it_was(runs):
    plain = (runs["ff"] / "timeseries.csv").read_text().splitlines()
    more = (runs["ff_record"] / "timeseries.csv").read_text().splitlines()
    assert len(plain) == len(more)
    head = more[0].split(",")
    assert head[:len(plain[0].split(","))] == plain[0].split(",")
    assert head[len(plain[0].split(",")):] == [f"{r}.{lab}" for r in EXTRA[:2] for lab in "XZM"] + \
        [f"{r}.value" for r in EXTRA[2:]]
    for a, b in zip(plain, more):      # each row of the plain run is the start of the other's
        assert b.startswith(a + ",")
    summary = json.loads((runs["ff_record"] / "summary.json").read_text())
    assert summary["scenario"]["output"]["record"][-4:] == list(EXTRA)


def test_the_run_commands_figures_are_the_plot_commands(runs, tmp_path, capsys):
    folder = runs["ff_record"]
    assert cli.main(["plot", str(folder), "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(figures.NAMES)
    for name in figures.NAMES:
        assert (tmp_path / name).read_bytes() == (folder / name).read_bytes(), name


def test_the_preview_at_1_and_2_s_is_the_recorded_row_against_the_truth_later(runs, monkeypatch):
    drawn = {}
    monkeypatch.setattr(figures, "save", lambda fig, path: drawn.setdefault(Path(path).stem, fig))
    run_data = figures.load(runs["ff_record"])
    figures.preview(run_data, Path("preview.png"))
    fig = drawn["preview"]
    assert "ff_W1: sea W1, FF, seeds sea 1, noise 2" in fig._suptitle.get_text()
    cols = read(runs["ff_record"] / "timeseries.csv")
    t = cols["time"]
    for ax, truth, row in ((fig.axes[0], "waves.tau_E.X", "dswp.tau_pred[{}].X"),
                           (fig.axes[3], "waves.zeta_vehicle.value", "dswp.zeta_pred[{}].value")):
        lines = {line.get_label().split(" s ahead")[0]: line for line in ax.lines}
        assert set(lines) == {f"truth ({truth})", "0", "1", "2"}
        for lead, j in (("0", 0), ("1", 10), ("2", 20)):
            x, y = lines[lead].get_xdata(), lines[lead].get_ydata()
            k = np.searchsorted(t, x - 1e-9)          # rows of the times predicted for
            assert np.array_equal(t[k], x)
            assert np.array_equal(y, cols[row.format(j)][k - j])     # made j steps earlier
            error = float(lines[lead].get_label().rsplit(" ", 1)[1])
            window = (t >= WARMUP - 1e-9) & (t <= STOP + 1e-9)
            kw = np.nonzero(window)[0]
            ref = np.sqrt(np.mean((cols[row.format(j)][kw - j] - cols[truth][kw]) ** 2)) / np.std(cols[truth][kw])
            assert error == pytest.approx(ref, abs=6e-4)
    # the preview is worth something: better than the truth's own spread at every look-ahead
    assert all(float(line.get_label().rsplit(" ", 1)[1]) < 1.0 for line in fig.axes[3].lines[1:])


def independent(folder: Path) -> dict:
    return support.metrics(folder, WARMUP, STOP)


def test_compare_gives_the_numbers_of_the_time_series(runs, tmp_path):
    out = tmp_path / "cmp.csv"
    assert cli.main(["compare", str(runs["cpd"]), str(runs["ff"]), "--csv", str(out),
                     "--figure", str(tmp_path / "errors.png")]) == 0
    with open(out) as f:
        rows = {r["run"]: r for r in csv.DictReader(f)}
    ref, ff = independent(runs["cpd"]), independent(runs["ff"])
    units = {q[0]: q[2] for q in compare.QUANTITIES}
    for key, unit in units.items():
        assert float(rows["cpd_W1"][f"{key}_{unit}"]) == pytest.approx(ref[key], rel=1e-9), key
        assert float(rows["ff_W1"][f"{key}_{unit}"]) == pytest.approx(ff[key], rel=1e-9), key
        assert float(rows["ff_W1"][f"{key}_change_pct"]) == pytest.approx(100 * (ff[key] / ref[key] - 1), rel=1e-9)
    for name, folder in (("cpd_W1", runs["cpd"]), ("ff_W1", runs["ff"])):
        # 3 s legs: both lose control early; the outcome says when, as the summary has it
        lost = json.loads((folder / "summary.json").read_text())["metrics"]["loss_of_control"]
        expected = f"completed, lost control at {lost['time']:g} s" if lost["lost_control"] else "completed"
        assert rows[name]["outcome"] == expected
    assert (tmp_path / "errors.png").stat().st_size > 0
