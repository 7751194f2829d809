"""Scenario format: defaults, every structural error named, and the parameter bindings."""
import pytest

from orchestrator import scenario as sc

BASE = """
[experiment]
stop = 1.0
[fmus.a]
fmu = "A.fmu"
[fmus.b]
fmu = "B.fmu"
[[connections]]
from = "a.y"
to = "b.u"
"""


def test_defaults_of_a_minimal_scenario(tmp_path):
    path = tmp_path / "my_case.toml"
    path.write_text(BASE)
    s = sc.load(path)
    assert s.name == "my_case"                     # default name: the file stem
    e = s.experiment
    assert (e.start, e.stop, e.step, e.warmup, e.algorithm) == (0.0, 1.0, 0.1, 0.0, "gauss-seidel")
    assert e.n_steps == 10
    assert s.record is None and s.base_dir == tmp_path
    assert list(s.fmus) == ["a", "b"] and s.connections[0].source == "a.y"


def test_step_count_survives_rounding():
    # 2.3 / 0.1 is 22.999999999999996 in floating point: still 23 steps, ending at stop.
    s = sc.loads(BASE.replace("stop = 1.0", "stop = 2.3"))
    e = s.experiment
    assert 2.3 / 0.1 != 23.0
    assert e.n_steps == 23
    assert abs(e.time(e.n_steps) - 2.3) < 1e-12


@pytest.mark.parametrize("text, culprit", [
    ("speed = 3\n" + BASE, "'speed'"),
    (BASE.replace("stop = 1.0", "stop = 1.0\nstpo = 2.0"), "'experiment.stpo'"),
    (BASE.replace('fmu = "A.fmu"', 'fmu = "A.fmu"\nparamters = {}'), "'fmus.a.paramters'"),
    (BASE.replace('to = "b.u"', 'to = "b.u"\nform = "x"'), "'connections[1].form'"),
    (BASE + '\n[output]\nrecords = ["a.y"]\n', "'output.records'"),
    (BASE + '\n[metrics]\nposes = "a.y"\n', "'metrics.poses'"),
    (BASE + '\n[sea]\nstate = "W1"\nHs = 2.0\n', "'sea.Hs'"),
    (BASE + '\n[geometry]\ndepth = 2.0\n', "'geometry.depth'"),
])
def test_unknown_keys_are_named(text, culprit):
    with pytest.raises(ValueError, match=culprit.replace("[", r"\[").replace("]", r"\]")):
        sc.loads(text)


@pytest.mark.parametrize("experiment, culprit", [
    ("stop = 1.0\nstep = 0.0", "experiment.step must be > 0, got 0.0"),
    ("stop = 1.0\nstep = -0.1", "experiment.step must be > 0"),
    ("start = 2.0\nstop = 1.0", "experiment.stop must be > experiment.start"),
    ("stop = 1.05", "not a whole number of steps"),
    ("stop = 1.0\nwarmup = 1.5", "experiment.warmup must lie in"),
    ("start = 0.5\nstop = 1.0\nwarmup = 0.2", "experiment.warmup must lie in"),
    ("stop = 1.0\nalgorithm = \"newton\"", "experiment.algorithm must be one of"),
    ("stop = \"soon\"", "experiment.stop must be a number"),
    ("stop = nan", "experiment.stop must be finite"),
    ("step = 0.1", "experiment.stop is missing"),
])
def test_bad_experiment_values(experiment, culprit):
    with pytest.raises(ValueError, match=culprit):
        sc.loads(BASE.replace("stop = 1.0", experiment))


@pytest.mark.parametrize("text, culprit", [
    (BASE.replace('from = "a.y"', 'from = "c.y"'), "unknown instance 'c'"),
    (BASE.replace('to = "b.u"', 'to = "bu"'), "'bu' is not of the form"),
    (BASE + '\n[output]\nrecord = ["z.x"]\n', r"output.record\[0\]: unknown instance 'z'"),
    (BASE + '\n[metrics]\npose = "q.eta"\n', "metrics.pose: unknown instance 'q'"),
    (BASE.replace('[fmus.a]\nfmu = "A.fmu"', '[fmus.a]\nparameters = {}'), "fmus.a.fmu is missing"),
    (BASE.replace("[fmus.a]", "[fmus.\"a.b\"]"), "instance names are identifiers"),
    (BASE.replace('fmu = "A.fmu"', 'fmu = "A.fmu"\nparameters = { gain = [1, 2] }'),
     "fmus.a.parameters.gain must be a float, int, bool or string"),
    (BASE + '\n[sea]\nseed = -1\n', "sea.seed must be an integer in \\[0, 2147483647\\]"),
    (BASE + '\n[noise]\nseed = true\n', "noise.seed must be an integer in \\[0, 2147483647\\]"),
    (BASE + '\n[geometry]\nwater_depth = 0.0\n', "geometry.water_depth must be > 0"),
    (BASE + '\n[sea]\nstate = 3\n', "sea.state must be a non-empty string"),
    ("[experiment]\nstop = 1.0\n", r"missing section \[fmus\]"),
    (BASE.replace("[experiment]\nstop = 1.0", ""), r"missing section \[experiment\]"),
    ("x = [", "not valid TOML"),
])
def test_structural_errors_name_the_culprit(text, culprit):
    with pytest.raises(ValueError, match=culprit):
        sc.loads(text)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ValueError, match="nope.toml"):
        sc.load(tmp_path / "nope.toml")


FULL = BASE + """
[sea]
state = "W2"
seed = 5
[noise]
seed = 9
[geometry]
buoy_distance = 40
water_depth = 30.0
"""


def test_bindings_follow_the_documented_table():
    s = sc.loads(FULL.replace("stop = 1.0", "stop = 20.0\nwarmup = 8.0\nstep = 0.05")
                 + "[mission]\ndepth = 6.0\nside = 2.0\nleg_duration = 3.0\n")
    declared = {"sea_state": "String", "wave_seed": "Integer", "noise_seed": "Integer",
                "water_depth": "Real", "buoy_distance": "Real", "start_x": "Real", "x0.x": "Real",
                "start_depth": "Real", "x0.depth": "Real", "side": "Real",
                "mission_start": "Real", "mission_duration": "Real", "dt": "Real", "other": "Real"}
    values = sc.resolve_parameters(s, "a", declared)
    assert values == {"sea_state": "W2", "wave_seed": 5, "noise_seed": 9, "water_depth": 30.0,
                      "buoy_distance": 40.0, "start_x": 40.0, "x0.x": 40.0, "start_depth": 6.0, "x0.depth": 6.0,
                      "side": 2.0, "mission_start": 8.0, "mission_duration": 12.0, "dt": 0.05}
    assert isinstance(values["start_x"], float) and isinstance(values["wave_seed"], int)


def test_bindings_apply_only_to_declared_parameters_and_instance_values_win():
    s = sc.loads(FULL.replace('fmu = "A.fmu"', 'fmu = "A.fmu"\nparameters = { wave_seed = 77, gain = 2 }'))
    values = sc.resolve_parameters(s, "a", {"wave_seed": "Integer", "gain": "Real", "dt": "Real"})
    assert values == {"wave_seed": 77, "gain": 2.0, "dt": 0.1}
    # Absent optional sections bind nothing.
    bare = sc.loads(BASE)
    assert sc.resolve_parameters(bare, "b", {"wave_seed": "Integer", "water_depth": "Real"}) == {}


@pytest.mark.parametrize("params, declared, culprit", [
    ("{ gian = 1.0 }", {"gain": "Real"}, "has no parameter 'gian'"),
    ("{ n = 1.5 }", {"n": "Integer"}, "parameter n is of type Integer, got the float 1.5"),
    ("{ n = true }", {"n": "Integer"}, "parameter n is of type Integer, got the bool"),
    ("{ g = true }", {"g": "Real"}, "parameter g is of type Real, got the bool"),
    ("{ flag = 1 }", {"flag": "Boolean"}, "parameter flag is of type Boolean, got the int"),
    ("{ mode = 3 }", {"mode": "String"}, "parameter mode is of type String, got the int"),
])
def test_parameter_names_and_types_are_checked(params, declared, culprit):
    s = sc.loads(BASE.replace('fmu = "A.fmu"', f'fmu = "A.fmu"\nparameters = {params}'))
    with pytest.raises(ValueError, match=f"fmus.a.parameters: .*{culprit}"):
        sc.resolve_parameters(s, "a", declared, "Probe")


@pytest.mark.parametrize("mission, ok", [("leg_duration = 3.0", True),      # 30 steps of 0.1 s
                                         ("leg_duration = 3.05", False),    # 30.5 steps
                                         ("leg_duration = 0.05", False)])   # half a step
def test_a_leg_that_is_not_a_whole_number_of_steps_is_refused_before_any_fmu(mission, ok):
    # The square's corners lie on the sample grid; the Reference FMU would refuse it at t = 0.
    s = sc.loads(FULL.replace("stop = 1.0", "stop = 20.0\nwarmup = 8.0") + f"[mission]\n{mission}\n")
    declared = {"mission_start": "Real", "mission_duration": "Real", "dt": "Real"}
    assert "mission_duration" in sc.resolve_parameters(s, "a", declared, "Probe")   # not the Reference
    if ok:
        assert sc.resolve_parameters(s, "a", declared, "Reference")["mission_duration"] == 12.0
    else:
        with pytest.raises(ValueError, match=r"mission.leg_duration = .* s is not a whole number of steps of 0.1 s "
                                             r"\(fmus.a's dt\)"):
            sc.resolve_parameters(s, "a", declared, "Reference")


def test_a_mission_that_starts_at_the_runs_end_is_refused():
    s = sc.loads(FULL.replace("stop = 1.0", "stop = 20.0\nwarmup = 20.0"))
    with pytest.raises(ValueError, match=r"the mission starts at t = 20.0 s .* none of it is in the run"):
        sc.resolve_parameters(s, "a", {"mission_start": "Real", "mission_duration": "Real", "dt": "Real"},
                              "Reference")


def test_a_choice_keeps_its_text_form_and_becomes_its_items_value():
    """An Integer choice (its items known from the FMU): the scenario's name, or the value
    itself, gives the item's value; anything else is refused naming every item."""
    items = {"sea_state": {"W1": 1, "W2": 2, "W3": 3, "JONSWAP": 4}}
    s = sc.loads(FULL)
    assert sc.resolve_parameters(s, "a", {"sea_state": "Integer"}, "", items) == {"sea_state": 2}
    own = 'fmu = "A.fmu"\nparameters = { sea_state = %s }'
    as_value = sc.loads(FULL.replace('fmu = "A.fmu"', own % "3"))
    assert sc.resolve_parameters(as_value, "a", {"sea_state": "Integer"}, "", items) == {"sea_state": 3}
    for bad in ('"W5"', "5", "true"):
        wrong = sc.loads(FULL.replace('fmu = "A.fmu"', own % bad))
        with pytest.raises(sc.ScenarioError, match=r"sea_state takes one of 'W1' \(1\), 'W2' \(2\), "
                                                   r"'W3' \(3\), 'JONSWAP' \(4\), got"):
            sc.resolve_parameters(wrong, "a", {"sea_state": "Integer"}, "", items)


def test_a_binding_of_the_wrong_type_names_the_binding():
    s = sc.loads(FULL)
    with pytest.raises(ValueError, match="sea.state bound to instance a: parameter sea_state is of type Real"):
        sc.resolve_parameters(s, "a", {"sea_state": "Real"})


def test_algorithm_override_keeps_the_rest():
    s = sc.loads(FULL)
    j = s.with_algorithm("jacobi")
    assert j.experiment.algorithm == "jacobi" and j.data["experiment"]["algorithm"] == "jacobi"
    assert j.fmus == s.fmus and j.experiment.stop == s.experiment.stop
    with pytest.raises(ValueError, match="algorithm"):
        s.with_algorithm("euler")


PHYSICS_DECLARED = {"munk": "String", "drag": "String", "wave_inertia": "String", "dt": "Real"}


def test_physics_reaches_every_fmu_that_declares_it_and_defaults_to_the_paper():
    bare = sc.loads(BASE)
    for inst in ("a", "b"):   # no [physics]: the paper preset, still applied to both
        assert sc.resolve_parameters(bare, inst, PHYSICS_DECLARED) == {
            "munk": "absolute", "drag": "absolute", "wave_inertia": "paper", "dt": 0.1}
    s = sc.loads(BASE + '[physics]\npreset = "consistent"\nmunk = "absolute"\n')
    for inst in ("a", "b"):
        assert sc.resolve_parameters(s, inst, PHYSICS_DECLARED) == {
            "munk": "absolute", "drag": "relative", "wave_inertia": "full", "dt": 0.1}


def test_an_instance_cannot_contradict_physics_but_may_repeat_it():
    text = BASE.replace('fmu = "A.fmu"', 'fmu = "A.fmu"\nparameters = { drag = "relative" }')
    with pytest.raises(sc.ScenarioError, match=r"fmus.a.parameters.drag = 'relative' contradicts physics.drag"):
        sc.resolve_parameters(sc.loads(text), "a", PHYSICS_DECLARED)
    agreed = sc.loads(text + '[physics]\ndrag = "relative"\n')
    assert sc.resolve_parameters(agreed, "a", PHYSICS_DECLARED)["drag"] == "relative"


def test_physics_predictor_changes_the_predicted_load_only():
    s = sc.loads(BASE + '[physics]\npreset = "consistent"\npredictor = { drag = "absolute" }\n')
    plant = sc.resolve_parameters(s, "a", PHYSICS_DECLARED, "WaveField")
    predictor = sc.resolve_parameters(s, "b", PHYSICS_DECLARED, sc.PREDICTOR_FMU)
    assert plant == {"munk": "relative", "drag": "relative", "wave_inertia": "full", "dt": 0.1}
    assert predictor == {**plant, "drag": "absolute"}
    # the predictor's own parameters must agree with [physics.predictor], not with [physics]
    text = BASE.replace('fmu = "B.fmu"', 'fmu = "B.fmu"\nparameters = { drag = "relative" }')
    mismatched = sc.loads(text + '[physics]\ndrag = "relative"\npredictor = { drag = "absolute" }\n')
    with pytest.raises(sc.ScenarioError, match="contradicts physics.drag"):
        sc.resolve_parameters(mismatched, "b", PHYSICS_DECLARED, sc.PREDICTOR_FMU)


def test_the_full_preset_reaches_both_fmus_with_every_term():
    from components.waves import physics
    declared = {term: "String" for term in sc.PHYSICS_TERMS}
    s = sc.loads(BASE + '[physics]\npreset = "full"\n')
    for inst, fmu in (("a", "WaveField"), ("b", sc.PREDICTOR_FMU)):
        assert sc.resolve_parameters(s, inst, declared, fmu) == physics.PRESETS["full"].as_dict()
    # a refinement without the term it refines is named before any FMU loads
    with pytest.raises(sc.ScenarioError, match="strip_velocity = 'rigid' needs drag = 'relative'"):
        sc.loads(BASE + '[physics]\npreset = "full"\npredictor = { drag = "absolute" }\n')


@pytest.mark.parametrize("physics, culprit", [
    ('preset = "nice"', "preset"), ('munk = "sideways"', "munk"), ("drag = 1", "physics.drag"),
    ('drift = "x"', "physics.drift"), ('predictor = { preset = "paper" }', "physics.predictor"),
    ('predictor = { drag = "sideways" }', "drag"), ('predictor = "paper"', "physics.predictor")])
def test_bad_physics_is_named(physics, culprit):
    with pytest.raises(sc.ScenarioError, match=culprit):
        sc.loads(BASE + f"[physics]\n{physics}\n")


def test_the_name_is_the_files_whatever_its_sections_hold():
    assert sc.loads('name = "mine"\n' + FULL).name == "mine"
    assert sc.loads(FULL, default_name="stem").name == "stem"
