"""The study file format, the plan (seeds, overrides, missing scenarios), a failed run
reported without losing the others, reuse of finished runs, the command line, and the
statistics against scipy."""
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from components.waves.field import SEA_STATES
from components.waves.physics import Physics
from orchestrator import scenario as sc
from scipy import stats

from orchestrator import cli
from orchestrator.study import statistics as report_stats
from orchestrator import study as st

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def write(tmp_path, text, name="s.toml"):
    p = Path(tmp_path) / name
    p.write_text(text)
    return p


BASIC = f"""
[study]
cases = ["W1", "W2"]
seeds = 3
wave_seed = 10
noise_seed = 20
[study.controllers]
cpd = "{SCENARIOS}/cpd_{{case}}.toml"
[study.controllers.ff_rel]
scenario = "{SCENARIOS}/ff_{{case}}.toml"
label = "FF, relative velocity"
physics = {{ drag = "relative" }}
parameters = {{ waves = {{ n_strips = 4 }}, dswp = {{ n_strips = 4 }} }}
[study.experiment]
stop = 330.0
"""


def test_plan_gives_every_controller_case_and_seed_with_paired_seeds(tmp_path):
    study = st.load(write(tmp_path, BASIC))
    runs = st.plan(study)
    assert len(runs) == 2 * 2 * 3
    keys = {r.key for r in runs}
    assert "ff_rel_W2_seed2" in keys
    for r in runs:   # the same seeds for every controller: comparisons are paired
        assert (r.sea_seed, r.noise_seed) == (10 + r.seed_index, 20 + r.seed_index)


def test_run_data_applies_case_seeds_overrides_and_parameters(tmp_path):
    study = st.load(write(tmp_path, BASIC))
    spec = next(r for r in st.plan(study) if r.key == "ff_rel_W2_seed1")
    data = st.scenario_data(study, spec, {"WaveField": Path("/x/WaveField.fmu")})
    original = tomllib.loads((SCENARIOS / "ff_W2.toml").read_text())
    assert data["sea"] == {"state": "W2", "seed": 11} and data["noise"] == {"seed": 21}
    assert data["experiment"]["stop"] == 330.0
    assert data["experiment"]["warmup"] == original["experiment"]["warmup"]
    assert data["fmus"]["waves"]["parameters"]["n_strips"] == 4
    assert data["fmus"]["dswp"]["parameters"]["n_strips"] == 4
    assert data["physics"] == {"drag": "relative"}
    assert sc.physics_of(data) == Physics(drag="relative")
    assert data["fmus"]["waves"]["fmu"] == "/x/WaveField.fmu"
    assert data["connections"] == original["connections"]
    st.parse_run(spec, data)   # a valid scenario


def test_study_physics_is_merged_under_the_controllers_physics(tmp_path):
    text = BASIC.replace("[study.experiment]", "[study.physics]\npreset = \"consistent\"\nmunk = \"absolute\"\n"
                         "[study.experiment]")
    study = st.load(write(tmp_path, text))
    by_key = {r.key: r for r in st.plan(study)}
    cpd = sc.physics_of(st.scenario_data(study, by_key["cpd_W1_seed0"]))
    ff_rel = sc.physics_of(st.scenario_data(study, by_key["ff_rel_W1_seed0"]))
    assert cpd == Physics(munk="absolute", drag="relative", wave_inertia="full")
    assert ff_rel == cpd   # the controller's drag = "relative" agrees with the preset's
    # a selection (the command line's --seeds, --stop, --controllers) keeps the physics
    chosen = st.select(study, controllers=["cpd"], seeds=1, experiment={"stop": 320.0})
    assert sc.physics_of(st.scenario_data(chosen, st.plan(chosen)[0])) == cpd


def test_a_bad_physics_value_in_a_study_names_its_key(tmp_path):
    with pytest.raises(st.StudyError, match="study.physics.*munk"):
        st.load(write(tmp_path, BASIC + "[study.physics]\nmunk = \"sideways\"\n"))


@pytest.mark.parametrize("text, message", [
    ("[study]\ncases = []\n[study.controllers]\na = 'x.toml'\n", "study.cases"),
    ("[study]\ncases = ['W1']\n", "study.controllers"),
    ("[study]\ncases = ['W1']\nseed = 3\n[study.controllers]\na = 'x.toml'\n", "unknown study key 'study.seed'"),
    ("[study]\ncases = ['W1']\nseeds = 0\n[study.controllers]\na = 'x.toml'\n", "study.seeds"),
    ("[study]\ncases = ['W1']\n[study.controllers]\na = 'x.toml'\n[study.experiment]\nstopp = 1.0\n",
     "study.experiment.stopp"),
    ("[study]\ncases = ['W1']\n[study.controllers]\na = 'x.toml'\n[[study.compare]]\ncandidate = 'a'\n"
     "baseline = 'b'\n", "study.compare[1].baseline"),
    ("[study]\ncases = ['W1']\n[study.controllers]\na = 'x.toml'\n[study.figures]\ntrajectory_case = 'W2'\n",
     "study.figures.trajectory_case"),
])
def test_bad_study_files_are_errors_naming_the_key(tmp_path, text, message):
    with pytest.raises(st.StudyError, match=message.replace("[", r"\[").replace("]", r"\]")):
        st.load(write(tmp_path, text))


def test_a_missing_scenario_fails_clearly_only_when_requested(tmp_path):
    text = BASIC.replace("[study.controllers.ff_rel]", f'nope = "{tmp_path}/nope_{{case}}.toml"\n'
                                                        "[study.controllers.ff_rel]")
    study = st.load(write(tmp_path, text))
    with pytest.raises(st.StudyError) as info:
        st.plan(study)
    assert "nope_W1.toml" in str(info.value) and "nope_W2.toml" in str(info.value)
    runs = st.plan(st.select(study, controllers=["cpd", "ff_rel"]))   # not requested: no error
    assert {r.controller for r in runs} == {"cpd", "ff_rel"}
    with pytest.raises(st.StudyError, match="unknown controller"):
        st.select(study, controllers=["nmpc2"])


def test_unknown_instance_in_parameter_overrides_is_an_error(tmp_path):
    text = BASIC.replace("dswp = {", "dswpp = {")
    study = st.load(write(tmp_path, text))
    spec = next(r for r in st.plan(study) if r.controller == "ff_rel")
    with pytest.raises(st.StudyError, match="no instance 'dswpp'"):
        st.scenario_data(study, spec)


FAILING = f"""
name = "failing"
[study]
cases = ["W1"]
seeds = 1
workers = 2
[study.controllers]
cpd = "{SCENARIOS}/cpd_{{case}}.toml"
[study.controllers.broken]   # a valid scenario whose WaveField refuses its parameters when made
scenario = "{SCENARIOS}/cpd_{{case}}.toml"
parameters = {{ waves = {{ n_components = 1 }} }}
[study.experiment]
stop = 3.0
warmup = 1.0
"""


@pytest.mark.slow
def test_a_failed_run_is_reported_without_losing_the_others_and_ok_runs_are_reused(tmp_path, study_fmu_dir):
    path = write(tmp_path, FAILING)
    out = tmp_path / "out"
    code = cli.main(["run", str(path), "--out", str(out), "--quiet", "--fmu-dir", str(study_fmu_dir)])
    assert code == 1   # a run failed
    manifest = json.loads((out / "study.json").read_text())
    status = {r["key"]: r for r in manifest["runs"]}
    assert status["cpd_W1_seed0"]["status"] == "ok"
    assert status["broken_W1_seed0"]["status"] in ("failed", "error")
    assert "n_components" in status["broken_W1_seed0"]["message"]
    runs = {r["key"]: r for r in json.loads((out / "report.json").read_text())["runs"]}
    assert runs["cpd_W1_seed0"]["values"]["surge_rmse"] > 0.0
    text = (out / "report.md").read_text()
    assert "## Runs that did not succeed" in text and "broken_W1_seed0" in text
    # the failed one is not in the statistics
    rows = json.loads((out / "report.json").read_text())["results"]
    broken = next(r for r in rows if r["controller"] == "broken" and r["metric"] == "surge_rmse")
    assert broken["n"] == 0

    again = st.run_study(st.load(path), out_dir=out, fmu_dir=study_fmu_dir, reuse=True)
    status = {r["key"]: r["status"] for r in again.runs}
    assert status["cpd_W1_seed0"] == "reused"
    assert status["broken_W1_seed0"] in ("failed", "error")


def test_a_case_that_is_no_sea_state_is_refused_before_any_run(tmp_path, study_fmu_dir, capsys):
    # one scenario file for every case: the case W9 reaches the WaveField's sea_state
    path = write(tmp_path, FAILING.replace('cases = ["W1"]', 'cases = ["W1", "W9"]')
                 .replace("cpd_{case}.toml", "cpd_W1.toml"))
    out = tmp_path / "out"
    code = cli.main(["run", str(path), "--out", str(out), "--quiet", "--fmu-dir", str(study_fmu_dir)])
    assert code == 2
    err = capsys.readouterr().err
    assert "W9" in err and "sea_state" in err
    assert not (out / "runs").exists() or not any((out / "runs").iterdir())


@pytest.mark.slow
def test_a_run_copied_from_another_studys_folder_is_reused_only_when_it_is_the_same_run(tmp_path, study_fmu_dir):
    # A sensitivity study shares its baseline arms with the main study: the copied runs are
    # reused (their FMUs live in the other folder, the other study uses more FMUs); a copied
    # run of another scenario is run anew.
    one = f"""
[study]
cases = ["W1"]
seeds = 1
[study.controllers]
cpd = "{SCENARIOS}/cpd_{{case}}.toml"
[study.experiment]
stop = 3.0
warmup = 1.0
"""
    two = one.replace('cpd = "', 'ff = "' + str(SCENARIOS) + '/ff_{case}.toml"\ncpd = "')
    first = st.run_study(st.load(write(tmp_path, one, "one.toml")), out_dir=tmp_path / "one",
                         fmu_dir=study_fmu_dir, quiet=True)
    assert first.ok, [(r["status"], r["message"]) for r in first.runs]
    import shutil
    target = tmp_path / "two"
    shutil.copytree(tmp_path / "one" / "runs" / "cpd_W1_seed0", target / "runs" / "cpd_W1_seed0")
    second = st.run_study(st.load(write(tmp_path, two, "two.toml")), out_dir=target,
                          fmu_dir=study_fmu_dir, quiet=True, reuse=True)
    status = {r["key"]: r["status"] for r in second.runs}
    assert status == {"cpd_W1_seed0": "reused", "ff_W1_seed0": "ok"}

    other = tmp_path / "three"
    shutil.copytree(tmp_path / "one" / "runs" / "cpd_W1_seed0", other / "runs" / "cpd_W1_seed0")
    third = st.run_study(st.load(write(tmp_path, one.replace("stop = 3.0", "stop = 3.4"), "three.toml")),
                         out_dir=other, fmu_dir=study_fmu_dir, quiet=True, reuse=True)
    assert {r["key"]: r["status"] for r in third.runs} == {"cpd_W1_seed0": "ok"}


def test_study_error_exits_with_status_2(tmp_path, capsys):
    path = write(tmp_path, "[study]\ncases = ['W1']\n[study.controllers]\na = 'missing_{case}.toml'\n")
    assert cli.main(["run", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "missing_W1.toml" in capsys.readouterr().err


@pytest.mark.parametrize("n", [2, 3, 7])
def test_interval_half_width_is_students_t(n):
    x = np.random.default_rng(n).normal(1.0, 0.3, n)
    est = report_stats.estimate(list(x))
    assert est.mean == pytest.approx(x.mean())
    lo, hi = stats.t.interval(0.95, n - 1, loc=x.mean(), scale=stats.sem(x))
    assert est.half == pytest.approx((hi - lo) / 2, rel=1e-12)


def test_one_sample_has_no_interval_and_reductions_are_paired():
    assert math.isnan(report_stats.estimate([2.0]).half)
    red = report_stats.reductions({0: 1.0, 1: 3.0, 2: 1.0}, {0: 2.0, 1: 2.0})
    assert red == {0: 50.0, 1: -50.0}


def test_the_study_modules_import_each_other_without_a_cycle():
    """orchestrator/study/: every import between its modules (also inside functions) goes
    one way (the former orchestrator/report.py and report_figures.py imported each other)."""
    import ast
    import graphlib

    folder = Path(__file__).resolve().parents[2] / "orchestrator" / "study"
    mods = {p.stem for p in folder.glob("*.py")} - {"__init__", "__main__"}
    graph = {}
    for m in mods:
        deps = set()
        for node in ast.walk(ast.parse((folder / f"{m}.py").read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                if node.module:
                    deps.add(node.module.split(".")[0])
                else:
                    deps |= {a.name for a in node.names}
        graph[m] = deps & mods
    assert graph["figures"] == {"results"} and "report" not in graph["figures"]
    list(graphlib.TopologicalSorter(graph).static_order())   # raises CycleError on a cycle


def test_a_case_outside_table_i_is_a_label_for_a_scenario_that_sets_its_own_sea(tmp_path):
    """cases = ["wind", "W1"] with ff_{case}.toml: the wind run keeps ff_wind.toml's JONSWAP sea
    (its Hs, Tp, depth and buoy distance), the W1 run gets sea state W1, both the study's seeds;
    the same case with one file for every case (no {case}) would be the run's sea state, which
    the WaveField does not take: refused naming the case, the file and the fix."""
    path = write(tmp_path, f"""
[study]
cases = ["wind", "W1"]
seeds = 2
[study.controllers]
ff = "{SCENARIOS}/ff_{{case}}.toml"
""")
    study = st.load(path)
    by_key = {r.key: st.scenario_data(study, r) for r in st.plan(study)}
    own = tomllib.loads((SCENARIOS / "ff_wind.toml").read_text())
    wind = by_key["ff_wind_seed1"]
    assert wind["sea"]["state"] == own["sea"]["state"] == "JONSWAP"
    assert wind["fmus"]["waves"]["parameters"] == own["fmus"]["waves"]["parameters"]
    assert wind["geometry"] == own["geometry"]
    assert (wind["sea"]["seed"], wind["noise"]["seed"]) == (2, 3)
    assert by_key["ff_W1_seed1"]["sea"]["state"] == "W1"
    sc.parse(wind, default_name="ff_wind_seed1", base_dir=SCENARIOS)
    study = st.load(write(tmp_path, f"[study]\ncases = ['wind']\n[study.controllers]\n"
                                    f"one = '{SCENARIOS}/ff_W1.toml'\n"))
    with pytest.raises(st.StudyError) as err:
        st.fmu_names(study, st.plan(study))          # before any FMU is built
    assert ("study case 'wind' (controller 'one', " in str(err.value)
            and "has no {case} in its name" in str(err.value) and '"one_{case}.toml"' in str(err.value))


def test_a_label_file_with_a_measured_sea_keeps_it(tmp_path):
    """A label's file whose [sea] is a spectrum file (no state) keeps that sea: the run is the
    file's run with the study's seeds, as the same file run alone with those seeds."""
    scen = tmp_path / "ff_site.toml"
    spectrum = SCENARIOS.parent / "examples" / "data" / "w2_spectrum.csv"
    scen.write_text((SCENARIOS.parent / "examples" / "own_sea" / "ff_spectrum.toml").read_text()
                    .replace('"../data/w2_spectrum.csv"', f'"{spectrum}"'))
    study = st.load(write(tmp_path, "[study]\ncases = ['site']\nseeds = 2\n"
                                    "[study.controllers]\nff = 'ff_{case}.toml'\n"))
    spec = st.plan(study)[1]
    data = st.scenario_data(study, spec)
    alone = tomllib.loads(scen.read_text())
    alone["sea"]["seed"], alone["noise"]["seed"] = spec.sea_seed, spec.noise_seed
    assert "state" not in data["sea"] and data["sea"] == alone["sea"]
    run = st.parse_run(spec, data).measured.parameters
    assert run["sea_state"] == "spectrum" and run == sc.parse(alone, base_dir=tmp_path).measured.parameters


def test_a_label_file_without_a_sea_of_its_own_is_refused_naming_it(tmp_path):
    """ff_{case}.toml for case 'bare' whose [sea] sets only a seed: the case would be the run's
    sea state 'bare', which the WaveField does not take; the error names the case, the
    controller, the file and the keys that give a file its own sea."""
    own = (SCENARIOS / "ff_wind.toml").read_text()
    (tmp_path / "ff_bare.toml").write_text(own.replace('state = "JONSWAP"\n', ""))
    assert "[sea]\nseed = 1" in (tmp_path / "ff_bare.toml").read_text()
    study = st.load(write(tmp_path, "[study]\ncases = ['bare']\n[study.controllers]\nff = 'ff_{case}.toml'\n"))
    with pytest.raises(st.StudyError) as err:
        st.scenario_data(study, st.plan(study)[0])
    msg = str(err.value)
    assert msg.startswith("study case 'bare' (controller 'ff', ") and "ff_bare.toml)" in msg
    assert "none of state, spectrum, record" in msg


@pytest.mark.parametrize("path", sorted(p.name for p in SCENARIOS.glob("*.toml")
                                        if st.is_study(SCENARIOS / p.name)))
def test_every_study_file_of_the_project_plans_runs_that_parse(path):
    """The shipped study files stay valid as the formats change: each plans, and each planned
    run's scenario (overrides and physics applied) parses and binds its physics."""
    study = st.load(SCENARIOS / path)
    runs = st.plan(study)
    assert len(runs) == len(study.cases) * len(study.controllers) * study.seeds
    for spec in runs[:: max(1, len(runs) // 40)]:
        data = st.scenario_data(study, spec)
        assert data["sea"]["state"] in SEA_STATES, (spec.key, data["sea"]["state"])   # the WaveField's
        scenario = sc.parse(data, default_name=spec.key, base_dir=SCENARIOS)
        sc.physics_of(scenario.data)
        sc.physics_of(scenario.data, predictor=True)
