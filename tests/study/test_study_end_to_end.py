"""A reduced study (W1 and W2, 2 seeds, C-PD, FF and NMPC when its scenarios exist; a 42 s
warm-up with a 40 s DSWP record, then an 18 s mission) run end to end through the worker
pool: every report file is written, and the report's numbers agree with an independent
computation from the runs' time series (RMSE, maximum error and thruster power from the CSV
columns, the T200 datasheet and the thruster layout; Student t intervals from scipy)."""
import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from orchestrator import study as st
from tests.support import independent

pytestmark = pytest.mark.slow   # a whole reduced study

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
CASES = ("W1", "W2")
SEEDS = 2
WARMUP, STOP = 42.0, 60.0
HAS_NMPC = all((SCENARIOS / f"nmpc_{c}.toml").is_file() for c in CASES)
CONTROLLERS = ("cpd", "ff") + (("nmpc",) if HAS_NMPC else ())
REPORT_FILES = ("study.json", "report.md", "results.csv", "runs.csv", "reductions.csv", "report.json",
                "trajectory.png", "time_history.png", "tracking_bars.png", "power_bars.png", "reductions.png")



def study_text() -> str:
    lines = ['name = "reduced"', "[study]", f"cases = {list(CASES)!r}".replace("'", '"'), f"seeds = {SEEDS}",
             "workers = 2", "[study.controllers]", f'cpd = "{SCENARIOS}/cpd_{{case}}.toml"']
    # A 40 s record (>= 50 m / 1.56 m/s, the slowest retained component) so that the
    # preview becomes valid within the short warm-up.
    for name in CONTROLLERS[1:]:
        lines += [f"[study.controllers.{name}]", f'scenario = "{SCENARIOS}/{name}_{{case}}.toml"',
                  "parameters = { dswp = { record_length = 40.0 } }"]
    lines += ["[study.experiment]", f"stop = {STOP}", f"warmup = {WARMUP}"]
    pairs = [("ff", "cpd")] + ([("nmpc", "ff")] if HAS_NMPC else [])
    for c, b in pairs:
        lines += ["[[study.compare]]", f'candidate = "{c}"', f'baseline = "{b}"']
    lines += ["[study.figures]", 'trajectory_case = "W1"', 'time_history_case = "W2"']
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def outcome(tmp_path_factory, study_fmu_dir):
    folder = tmp_path_factory.mktemp("study")
    path = folder / "reduced.toml"
    path.write_text(study_text())
    # An override every run takes (--set; the step it already has, so the runs are the study's own)
    study = st.select(st.load(path), overrides=["experiment.step=0.1"])
    return st.run_study(study, out_dir=folder / "out", fmu_dir=study_fmu_dir)


def independent_metrics(run_dir: Path) -> dict:
    """RMSE, max error (pitch in degrees) and mean power of one run from its CSV columns."""
    return independent.metrics(run_dir, WARMUP, STOP)


def read_csv(path: Path):
    with open(path) as f:
        return list(csv.DictReader(f))


def interval(x):
    x = np.asarray(x, dtype=float)
    return x.mean(), stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x))


def test_every_run_succeeds_and_every_report_file_is_written(outcome):
    out = outcome.out_dir
    assert outcome.ok, [(r["key"], r["status"], r["message"]) for r in outcome.runs]
    assert len(outcome.runs) == len(CONTROLLERS) * len(CASES) * SEEDS
    for name in REPORT_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    for ctrl in CONTROLLERS:
        for case in CASES:
            for i in range(SEEDS):
                run = out / "runs" / f"{ctrl}_{case}_seed{i}"
                summary = json.loads((run / "summary.json").read_text())
                # seed i: sea.seed = 1 + i, noise.seed = 2 + i, the case as sea state
                assert summary["seeds"] == {"sea.seed": 1 + i, "noise.seed": 2 + i}
                assert summary["scenario"]["sea"]["state"] == case
                assert summary["experiment"]["stop"] == STOP and summary["experiment"]["warmup"] == WARMUP
                assert summary["scenario"]["experiment"]["step"] == 0.1          # the override
    assert json.loads((out / "study.json").read_text())["overrides"] == {"experiment.step": 0.1}
    # runs.csv carries each run's outcome and first event as its summary.json has them
    import csv
    with open(out / "runs.csv") as f:
        for row in csv.DictReader(f):
            summary = json.loads((out / row["folder"] / "summary.json").read_text())
            assert row["outcome"] == summary["outcome"]
            events = summary["events"]
            assert row["first_event_s"] == (str(events[0]["time"]) if events else "")
    text = (out / "report.md").read_text()
    assert "## Tracking error and power per case and controller" in text
    assert "## Comparisons (reductions paired by seed)" in text
    if HAS_NMPC:
        assert "## Against the paper (NMPC against FF)" in text


def test_the_preview_is_valid_in_the_mission_so_the_comparisons_are_not_trivial(outcome):
    """With the shortened record the DSWP's preview is valid over the whole mission window
    and the FF's feed-forward acts: FF is not C-PD there."""
    path = outcome.out_dir / "runs" / "ff_W1_seed0" / "timeseries.csv"
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    t = data[:, 0]
    assert np.all(data[t >= WARMUP, header.index("dswp.preview_valid")] == 1.0)
    assert np.max(np.abs(data[t >= WARMUP, header.index("controller.mu_ff.surge")])) > 0.05


def test_report_numbers_agree_with_an_independent_computation_from_the_time_series(outcome):
    out = outcome.out_dir
    rows = {(r["controller"], r["case"], r["metric"]): r for r in read_csv(out / "results.csv")}
    per_run = {(c, k, i): independent_metrics(out / "runs" / f"{c}_{k}_seed{i}")
               for c in CONTROLLERS for k in CASES for i in range(SEEDS)}
    for ctrl in CONTROLLERS:
        for case in CASES:
            for metric in ("surge_rmse", "heave_rmse", "pitch_rmse", "surge_max", "heave_max", "pitch_max", "power",
                           "ratio_position"):
                x = [per_run[ctrl, case, i][metric] for i in range(SEEDS)]
                mean, half = interval(x)
                row = rows[ctrl, case, metric]
                assert int(row["n"]) == SEEDS
                assert float(row["mean"]) == pytest.approx(mean, rel=1e-9), (ctrl, case, metric)
                assert float(row["ci95_half"]) == pytest.approx(half, rel=1e-9), (ctrl, case, metric)
                assert float(row["seed0"]) == pytest.approx(x[0], rel=1e-9)


def test_paired_reductions_agree_with_an_independent_computation(outcome):
    out = outcome.out_dir
    rows = {(r["candidate"], r["baseline"], r["case"], r["quantity"]): r for r in read_csv(out / "reductions.csv")}
    pairs = [("ff", "cpd")] + ([("nmpc", "ff")] if HAS_NMPC else [])
    for c, b in pairs:
        per_seed_avg = {q: [] for q in ("surge_rmse", "pitch_max")}
        for i in range(SEEDS):
            for q in per_seed_avg:
                per_seed_avg[q].append(np.mean([
                    100 * (1 - independent_metrics(out / "runs" / f"{c}_{k}_seed{i}")[q]
                           / independent_metrics(out / "runs" / f"{b}_{k}_seed{i}")[q]) for k in CASES]))
        for case in CASES:
            for q in ("surge_rmse", "heave_rmse", "pitch_rmse", "heave_max"):
                r = [100 * (1 - independent_metrics(out / "runs" / f"{c}_{case}_seed{i}")[q]
                            / independent_metrics(out / "runs" / f"{b}_{case}_seed{i}")[q]) for i in range(SEEDS)]
                mean, half = interval(r)
                row = rows[c, b, case, q]
                assert float(row["mean_pct"]) == pytest.approx(mean, rel=1e-9, abs=1e-9), (c, b, case, q)
                assert float(row["ci95_half_pct"]) == pytest.approx(half, rel=1e-9, abs=1e-9), (c, b, case, q)
        # 'average': per seed, the mean over the cases, then the interval over the seeds
        for q, values in per_seed_avg.items():
            mean, half = interval(values)
            row = rows[c, b, "average", q]
            assert float(row["mean_pct"]) == pytest.approx(mean, rel=1e-9, abs=1e-9)
            assert float(row["ci95_half_pct"]) == pytest.approx(half, rel=1e-9, abs=1e-9)


def test_the_report_can_be_regenerated_from_the_folder(outcome):
    """The report depends only on the study folder: writing it again gives the same tables."""
    from orchestrator import report

    out = outcome.out_dir
    before = {n: (out / n).read_text() for n in ("results.csv", "reductions.csv", "runs.csv")}
    report.write_report(out, figures=False)
    assert {n: (out / n).read_text() for n in before} == before


def test_side_by_side_shows_each_study_as_its_report_does(outcome, tmp_path):
    """Two reports side by side: a study beside itself gives identical columns, and each cell
    is the report's own number (results.csv)."""
    import csv
    from orchestrator.study import side_by_side, report

    out = outcome.out_dir
    text = side_by_side.markdown([side_by_side.load(out), side_by_side.load(out)])
    lines = [l for l in text.splitlines() if l.startswith("| W1 | ")]
    assert lines and len(lines) % 2 == 0
    for first, second in zip(lines[::2], lines[1::2]):
        assert first == second
    with open(out / "results.csv") as f:
        row = next(r for r in csv.DictReader(f) if r["case"] == "W1" and r["metric"] == "surge_rmse")
    cell = report.fmt(float(row["mean"]), float(row["ci95_half"]) if row["ci95_half"] else None)
    assert any(f"| {cell} |" in l for l in lines)
    assert side_by_side.main([str(tmp_path / "nothing")]) == 2
