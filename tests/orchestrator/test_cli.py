"""The list, describe and build commands."""
from orchestrator import cli

from .helpers import scenario_text, write_scenario


def test_list_shows_scenarios_with_descriptions_and_buildable_fmus(tmp_path, capsys):
    text = 'description = "a probe on its own"\n' + scenario_text({"a": "Probe.fmu"})
    write_scenario(tmp_path, text, "solo.toml")
    assert cli.main(["list", "--scenarios", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "solo" in out and "a probe on its own" in out
    for name in ("WaveField", "Vehicle", "EKF", "Reference", "CPD"):
        assert name in out


def test_describe_lists_variables_with_causality_unit_and_start(toy_fmus, capsys):
    assert cli.main(["describe", str(toy_fmus["Probe"]), "--all"]) == 0
    rows = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines()[3:]
            if line.strip() and "depends on" not in line}
    assert rows["u.a"][:5] == ["u.a", "input", "Real", "m", "0"]
    assert rows["force.v"][:4] == ["force.v", "input", "Real", "N"]
    assert rows["fail_mode"][:4] == ["fail_mode", "parameter", "String", "raise"]
    assert rows["y.a"][:3] == ["y.a", "output", "Real"]


def test_describe_an_unknown_fmu(capsys):
    assert cli.main(["describe", "NoSuchFmu"]) == 2
    assert "unknown FMU 'NoSuchFmu'" in capsys.readouterr().err


def test_build_builds_into_the_given_folder(tmp_path, capsys):
    assert cli.main(["build", "Reference", "--fmu-dir", str(tmp_path)]) == 0
    assert (tmp_path / "Reference.fmu").is_file()
    assert cli.main(["build", "Nope", "--fmu-dir", str(tmp_path)]) == 2
    assert "unknown FMU(s) ['Nope']" in capsys.readouterr().err
