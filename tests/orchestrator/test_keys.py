"""The key declarations (orchestrator.keys) against what the parsers do: every declared key is
accepted where it is declared, every key the parsers accept is declared, a declared default is
the value the parser uses when the key is absent, and a wrong value is refused naming the key."""
import pytest

from orchestrator import keys, scenario as sc
from orchestrator.study import planning

from .test_scenario import BASE

PLAIN = [k for k in keys.SCENARIO_KEYS if k.section in ("sea", "noise", "geometry")]
# The sea from data names files and depends on its sibling keys: accepted and parsed in
# tests/orchestrator/test_measured_sea.py; here only the refusal of a wrong type.
FROM_FILE = {"sea.spectrum", "sea.spectrum_time", "sea.record"}
# A value of the wrong type for each declared type.
WRONG = {"number": '"fast"', "seed": "-1", "boolean": '"yes"', "string": "3", "choice": '"nope"',
         "integer": "1.5", "list of strings": "[1]", "table": "3"}
# A valid value of each type, for a key with no choices.
GOOD = {"number": "12.0", "seed": "7", "boolean": "true", "string": '"W2"', "integer": "3"}


def _with(section: str, name: str, value: str) -> str:
    return BASE + f"\n[{section}]\n{name} = {value}\n"


@pytest.mark.parametrize("key", [k for k in PLAIN if k.path not in FROM_FILE], ids=lambda k: k.path)
def test_every_plain_scenario_key_is_accepted_and_kept(key):
    value = f'"{key.choices[0]}"' if key.choices else GOOD[key.type]
    s = sc.loads(_with(key.section, key.name, value))
    assert key.name in getattr(s, key.section)


@pytest.mark.parametrize("key", PLAIN, ids=lambda k: k.path)
def test_a_wrong_value_is_refused_naming_the_key(key):
    with pytest.raises(sc.ScenarioError, match=key.path.replace(".", r"\.")):
        sc.loads(_with(key.section, key.name, WRONG[key.type]))


def test_declared_defaults_are_the_parsers_defaults():
    s = sc.loads(BASE)
    e = s.experiment
    d = keys.SCENARIO
    assert (e.start, e.step, e.algorithm) == (d["experiment.start"].default, d["experiment.step"].default,
                                              d["experiment.algorithm"].default)
    assert e.warmup == e.start and d["experiment.warmup"].default_doc == "experiment.start"
    for role, ref in s.roles.items():
        assert d[f"metrics.{role}"].default == ref
    assert sc.physics_of({}) == sc.physics_of({"physics": {"preset": d["physics.preset"].default}})


# A valid value of the keys outside the plain sections (the experiment's must fit stop = 1).
SAMPLE = {"experiment.start": "0.0", "experiment.step": "0.1", "experiment.warmup": "0.0",
          "experiment.algorithm": '"jacobi"', "output.record": '["a.y"]', "physics.predictor": "{}",
          "mission.side": "2.0"}   # (12 m would lift the square's top side out of the water)


@pytest.mark.parametrize("key", [k for k in keys.SCENARIO_KEYS if k.section in sc._SECTIONS
                                 and k.path != "experiment.stop" and k.path not in FROM_FILE],
                         ids=lambda k: k.path)
def test_every_declared_section_key_parses(key):
    value = SAMPLE.get(key.path) or ('"a.y"' if key.section == "metrics" else None) or (
        f'"{key.choices[0]}"' if key.choices else GOOD[key.type])
    if key.section == "experiment":
        text = BASE.replace("[experiment]\nstop = 1.0", f"[experiment]\nstop = 1.0\n{key.name} = {value}")
    else:
        text = _with(key.section, key.name, value)
    s = sc.loads(text)
    assert key.name in s.data[key.section]


def test_every_study_key_is_declared():
    s = keys.sections(keys.STUDY_KEYS)
    assert set(planning._STUDY_KEYS) == set(s["study"])
    assert planning.EXPERIMENT_KEYS == keys.sections(keys.SCENARIO_KEYS)["experiment"]
    with pytest.raises(planning.StudyError, match="study.sedes"):
        planning.parse({"study": {"cases": ["W1"], "sedes": 2, "controllers": {"a": "a.toml"}}})


def test_declared_study_defaults_are_the_parsers_defaults(tmp_path):
    st = planning.parse({"study": {"cases": ["W1"], "controllers": {"cpd": "cpd_{case}.toml"}}},
                        base_dir=tmp_path)
    d = keys.STUDY
    assert (st.seeds, st.wave_seed, st.noise_seed, st.run_figures) == (
        d["study.seeds"].default, d["study.wave_seed"].default, d["study.noise_seed"].default,
        d["study.run_figures"].default)


def test_a_declaration_checks_its_own_range():
    step = keys.SCENARIO["experiment.step"]
    assert step.check(0.1) == 0.1
    with pytest.raises(ValueError, match=r"experiment\.step must be > 0"):
        step.check(0.0)
    with pytest.raises(ValueError, match="must be one of"):
        keys.SCENARIO["experiment.algorithm"].check("gauss")
