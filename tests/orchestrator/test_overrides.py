"""``--set KEY=VALUE`` and the API's overrides (orchestrator.overrides): a value reads as the
file's TOML would, a key is the scenario reference's dotted path, and the result is parsed
and checked exactly as a file."""
import pytest

from orchestrator import overrides as ov
from orchestrator.scenario import ScenarioError


@pytest.mark.parametrize("text, expected", [
    ("mission.depth=12", ("mission.depth", 12)),
    ("mission.depth = 12.5", ("mission.depth", 12.5)),
    ("sea.state=W2", ("sea.state", "W2")),                  # not TOML: the text itself
    ('sea.state="1"', ("sea.state", "1")),                  # quoted: a string that reads as a number
    ("sea.scale_to_Hs=true", ("sea.scale_to_Hs", True)),
    ("fmus.controller.parameters.N=15", ("fmus.controller.parameters.N", 15)),
    ("fmus.vehicle.parameters.sigma=[0.1, 0.1, 0.01, 0.05, 0.05, 0.01]",
     ("fmus.vehicle.parameters.sigma", [0.1, 0.1, 0.01, 0.05, 0.05, 0.01])),
    ("name=a=b", ("name", "a=b")),
])
def test_an_assignment_reads_its_value_as_toml(text, expected):
    assert ov.parse_assignment(text) == expected


@pytest.mark.parametrize("text", ["mission.depth", "=12", "mission..depth=1", ".depth=1"])
def test_a_malformed_assignment_is_a_named_error(text):
    with pytest.raises(ScenarioError, match="KEY=VALUE|dotted path"):
        ov.normalise([text])


def test_a_parameter_name_keeps_its_dots():
    assert ov.split_key("fmus.vehicle.parameters.x0.depth") == ["fmus", "vehicle", "parameters", "x0.depth"]
    assert ov.split_key("physics.predictor.drag") == ["physics", "predictor", "drag"]


def test_apply_writes_into_a_copy_and_refuses_a_key_below_a_value():
    data = {"experiment": {"stop": 600.0}, "fmus": {"vehicle": {"fmu": "Vehicle"}},
            "connections": [{"from": "a.x", "to": "b.y"}]}
    out = ov.apply(data, {"experiment.stop": 330.0, "mission.depth": 12.0,
                          "fmus.vehicle.parameters.x0.depth": 12.0})
    assert out == {"experiment": {"stop": 330.0}, "mission": {"depth": 12.0},
                   "fmus": {"vehicle": {"fmu": "Vehicle", "parameters": {"x0.depth": 12.0}}},
                   "connections": [{"from": "a.x", "to": "b.y"}]}
    assert data["experiment"]["stop"] == 600.0 and "mission" not in data
    with pytest.raises(ScenarioError, match=r"experiment.stop is 600.0, not a table"):
        ov.apply(data, ["experiment.stop.x=1"])
    with pytest.raises(ScenarioError, match="connections is an array of tables: edit the file"):
        ov.apply(data, ["connections.from=c.z"])


# --- through the command line and the study command
from pathlib import Path  # noqa: E402

from orchestrator import cli  # noqa: E402
from orchestrator.study import planning  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("setting, message", [
    ("mission.depht=12", "error: unknown scenario key 'mission.depht' (allowed in mission: ['depth', 'start_x', "
                         "'side', 'leg_duration']) (from --set mission.depht=12)"),
    ("mission.depth=-3", "error: mission.depth must be > 0, got -3.0 (from --set mission.depth=-3)"),
    ("sea.seed=1.5", "error: sea.seed must be an integer in [0, 2147483647]"),
    ("experiment.stop=fast", "error: experiment.stop must be a number, got 'fast' (from --set experiment.stop=fast)"),
    ("fmus.controller.parameters.N=15", "error: fmus.controller.parameters: FMU CPD has no parameter 'N'"),
    ("fmus.controler.parameters.N=15", "error: fmus.controler.fmu is missing"),
])
def test_a_bad_override_is_the_files_error_naming_the_override(setting, message, capsys, tmp_path):
    code = cli.main(["run", str(ROOT / "scenarios" / "cpd_W1.toml"), "--set", setting, "--out", str(tmp_path / "o")])
    assert code == 2
    assert capsys.readouterr().err.strip().startswith(message)
    assert not (tmp_path / "o").exists()                 # nothing ran


def test_an_override_is_the_same_scenario_as_the_file_that_says_it(tmp_path):
    text = (ROOT / "scenarios" / "cpd_W1.toml").read_text()
    edited = tmp_path / "cpd_W1.toml"
    edited.write_text(text.replace("[noise]", "[mission]\ndepth = 12.0\nleg_duration = 50.0\n\n[noise]")
                      .replace("stop = 600.0", "stop = 330.0"))
    from orchestrator import api
    a = api.load(ROOT / "scenarios" / "cpd_W1.toml", ["mission.depth=12.0", "mission.leg_duration=50",
                                                     "experiment.stop=330"])
    b = api.load(edited)
    assert (a.experiment, a.mission, a.fmus, a.connections) == (b.experiment, b.mission, b.fmus, b.connections)
    assert a.overrides == {"mission.depth": 12.0, "mission.leg_duration": 50, "experiment.stop": 330}
    assert b.overrides == {}


def test_a_study_refuses_the_keys_it_sets_itself():
    study = planning.load(ROOT / "scenarios" / "paper.toml")
    for key in ("sea.state", "sea.seed", "noise.seed", "name"):
        with pytest.raises(ScenarioError, match=f"--set {key}: the study sets it in every run"):
            planning.select(study, overrides=[f"{key}=1"])
    chosen = planning.select(study, controllers=["cpd"], cases=["W1"], overrides=["mission.depth=12"])
    spec = planning.plan(chosen)[0]
    data = planning.scenario_data(chosen, spec)
    assert data["mission"]["depth"] == 12 and data["sea"]["state"] == "W1" and data["name"] == spec.key
    assert planning.parse_run(spec, data).mission.depth == 12.0
