"""orchestrator.study.paired: arms of two study folders compared per seed give the reductions
computed by hand from the runs' own metrics, the paper's claims when the arms are nmpc and ff,
and a refusal when the runs are not pairs (other seeds or another mission window)."""
import json
import math

import pytest

from orchestrator.study import paired

DOFS = ("surge", "heave", "pitch")


def study(folder, name, controller, values, sea_seed0=1, stop=600.0):
    """A study folder of one controller, case W1, seeds i with the given (surge, heave, pitch
    [rad]) RMSE per seed; maximum errors twice the RMSE; power 400 W."""
    runs = []
    for i, (s, h, p) in enumerate(values):
        key = f"{controller}_W1_seed{i}"
        run_dir = folder / "runs" / key
        run_dir.mkdir(parents=True)
        metrics = {d: {"rmse": v, "max_error": 2 * v} for d, v in zip(DOFS, (s, h, p))}
        metrics["power"] = {"mean_W": 400.0 + i}
        metrics["loss_of_control"] = {"lost_control": i == 0}
        (run_dir / "summary.json").write_text(json.dumps(
            {"status": "ok", "metrics": metrics, "experiment": {"start": 0.0, "warmup": 300.0, "stop": stop,
                                                                "step": 0.1}}))
        runs.append({"key": key, "controller": controller, "case": "W1", "seed_index": i,
                     "sea_seed": sea_seed0 + i, "noise_seed": 2 + i, "folder": f"runs/{key}", "status": "ok"})
    (folder / "study.json").write_text(json.dumps(
        {"name": name, "cases": ["W1"], "controllers": {controller: {"label": controller.upper(), "scenario": "x"}},
         "physics": {}, "runs": runs}))
    return folder


def test_reductions_and_claims_are_those_of_the_runs(tmp_path):
    a = study(tmp_path / "a", "paper", "nmpc", [(0.1, 0.1, 0.02), (0.2, 0.1, 0.03), (0.1, 0.3, 0.01)])
    b = study(tmp_path / "b", "authors", "ff_authors", [(0.2, 0.2, 0.04), (0.25, 0.2, 0.02), (0.2, 0.4, 0.02)])
    text, analysis = paired.paired([("nmpc", a, "nmpc"), ("ff", b, "ff_authors")], [("nmpc", "ff")])
    row = next(r for r in analysis["reductions"] if r["case"] == "W1" and r["quantity"] == "pitch_rmse")
    want = [100 * (1 - c / b) for c, b in ((0.02, 0.04), (0.03, 0.02), (0.01, 0.02))]
    assert row["n"] == 3 and math.isclose(row["mean"], sum(want) / 3, rel_tol=1e-12)
    position = next(r for r in analysis["reductions"] if r["case"] == "average" and r["quantity"] == "position_rmse")
    per_seed = [(100 * (1 - cs / bs) + 100 * (1 - ch / bh)) / 2
                for (cs, ch, _), (bs, bh, _) in zip([(0.1, 0.1, 0), (0.2, 0.1, 0), (0.1, 0.3, 0)],
                                                    [(0.2, 0.2, 0), (0.25, 0.2, 0), (0.2, 0.4, 0)])]
    assert math.isclose(position["mean"], sum(per_seed) / 3, rel_tol=1e-12)
    assert {c["claim"] for c in analysis["claims"]} >= {"RMSE reduction, attitude (pitch), average over the cases"}
    lost = next(r for r in analysis["loss_of_control"] if r["controller"] == "ff")
    assert (lost["k"], lost["n"]) == (1, 3)
    assert "FF_AUTHORS (authors)" in text and "Against the paper" in text


def test_runs_that_are_not_pairs_are_refused(tmp_path, capsys):
    a = study(tmp_path / "a", "one", "nmpc", [(0.1, 0.1, 0.02)])
    other_sea = study(tmp_path / "b", "two", "ff", [(0.2, 0.2, 0.04)], sea_seed0=7)
    with pytest.raises(paired.PairedError, match="not a pair: sea/noise seeds 1/2 against 7/2"):
        paired.paired([("nmpc", a, "nmpc"), ("ff", other_sea, "ff")], [("nmpc", "ff")])
    short = study(tmp_path / "c", "three", "ff", [(0.2, 0.2, 0.04)], stop=330.0)
    with pytest.raises(paired.PairedError, match="mission windows"):
        paired.paired([("nmpc", a, "nmpc"), ("ff", short, "ff")], [("nmpc", "ff")])
    assert paired.main(["--arm", f"nmpc={a}:nmpc", "--arm", f"ff={a}:cpd", "--compare", "nmpc:ff"]) == 2
    assert "has no controller 'cpd'" in capsys.readouterr().err


def test_arms_of_the_same_label_are_told_apart_by_their_names(tmp_path):
    """The same study and controller before and after a change (two folders): each arm's rows
    and the comparison carry the arm's name, and an arm whose label is its own keeps it."""
    old = study(tmp_path / "old", "realtime", "nmpc_robust", [(0.1, 0.1, 0.02), (0.2, 0.1, 0.03)])
    new = study(tmp_path / "new", "realtime", "nmpc_robust", [(0.1, 0.1, 0.01), (0.2, 0.1, 0.02)])
    ff = study(tmp_path / "ff", "realtime", "ff", [(0.2, 0.2, 0.04), (0.25, 0.2, 0.02)])
    text, analysis = paired.paired([("after", new, "nmpc_robust"), ("before", old, "nmpc_robust"),
                                    ("ff", ff, "ff")], [("after", "before")])
    assert "after: NMPC_ROBUST (realtime) vs before: NMPC_ROBUST (realtime)" in text
    assert "| W1 | before: NMPC_ROBUST (realtime) |" in text and "| W1 | FF (realtime) |" in text
