"""``python -m fmus check`` on small pythonfmu FMUs: a correct one passes everything, each
defective one fails exactly the check of its defect (tests/checker/fmus/checkee.py)."""
from __future__ import annotations

import json
import os

import pytest

from fmucheck import CHECKS
from fmucheck.checks import GROUNDS, POLICY_CHECKS
from fmucheck.cli import USAGE

from .conftest import run_check, statuses
from .variants import VARIANTS

pytestmark = pytest.mark.slow   # each check runs the FMU in child processes: about 5 s of CPU a test

DEFECTS = [d for d, check in VARIANTS.items() if check]


@pytest.mark.parametrize("defect", ["none", "minimal", "euler"])
def test_correct_fmus_pass_every_check(verdict, defect):
    code, doc, out = verdict(defect)
    st = statuses(doc)
    assert list(st) == list(CHECKS)
    assert [c for c, s in st.items() if s == "FAIL"] == [], out
    assert code == 0
    if defect == "minimal":  # declares less: no state, a fixed step, no DefaultExperiment
        assert st["state"] == "SKIP"
        ev = {r["check"]: r["evidence"] for r in doc["results"]}
        assert ev["simulate"].startswith("no DefaultExperiment")
        assert "refused h/2" in ev["variable-step"]
        assert doc["experiment"]["notes"] == ["no DefaultExperiment"]
    elif defect == "euler":   # results depend on the step, and converge as it halves
        ev = {r["check"]: r["evidence"] for r in doc["results"]}
        assert "results converge as the step halves" in ev["variable-step"], ev["variable-step"]
        assert "SKIP" not in st.values(), out
    else:
        assert "SKIP" not in st.values(), out


@pytest.mark.parametrize("defect", DEFECTS)
def test_each_defect_fails_exactly_its_check(verdict, defect):
    code, doc, out = verdict(defect)
    st = statuses(doc)
    failed = {c for c, s in st.items() if s == "FAIL"}
    expected = VARIANTS[defect]
    if defect == "casadi_exit" and st["exit-c"] == "SKIP":
        pytest.skip("no C host here: " + next(r["evidence"] for r in doc["results"] if r["check"] == "exit-c"))
    assert failed == {expected}, out
    if expected in POLICY_CHECKS:   # reported apart, not counted without --strict
        assert code == 0 == doc["failures"]
        assert "[policy, not counted" in out and "1 policy check failed, not counted" in out, out
    else:
        assert code == len(failed) == doc["failures"]
    # The one line of evidence names what went wrong.
    evidence = next(r["evidence"] for r in doc["results"] if r["check"] == expected)
    assert {"exit-c": "did not exit 0", "variable-step": "do not converge as the step halves",
            "tunable-parameter": "no output changed", "instances": "differs from its run alone",
            "nan-input": "Fatal", "dependencies": "y moved when u",
            "fixed-parameter": "accepted with status OK, reads back 0.6",
            "reset": "after fmi2Reset mid-run, parameter gain reads 2.02",
            "start-values": "x0: the model description says 0.01, a fresh instance reads 0.010000000000000002",
            }[expected] in evidence, evidence


def test_each_line_says_pass_fail_or_skip(verdict):
    code, doc, out = verdict("step_lie")
    lines = [ln.strip() for ln in out.splitlines() if ln.startswith("  ") and ln.strip().split()[0] in
             ("PASS", "FAIL", "SKIP")]
    assert [ln.split()[1] for ln in lines] == list(CHECKS)
    assert all(len(ln.split(maxsplit=2)) == 3 for ln in lines)  # status, check, evidence


def test_inputs_from_a_csv_reach_the_fmu(variant_fmu, tmp_path):
    # u is NaN from t = 0.5 s: the correct FMU refuses the step there (Discard), which the
    # run reports with the time.
    csv = tmp_path / "u.csv"
    csv.write_text("time,u\n0.0,0.0\n0.45,0.0\n0.5,nan\n1.0,nan\n")
    out = tmp_path / "r.json"
    proc = run_check(variant_fmu("none"), "--inputs", csv, "--checks", "simulate", "--json", out)
    assert proc.returncode == 1, proc.stdout
    ev = json.loads(out.read_text())["results"][0]["evidence"]
    assert "Discard" in ev and "t = 0.5 s" in ev and "refused" in ev, ev


def test_unknown_input_column_is_a_usage_error(variant_fmu, tmp_path):
    csv = tmp_path / "bad.csv"
    csv.write_text("time,v\n0.0,1.0\n1.0,1.0\n")
    proc = run_check(variant_fmu("none"), "--inputs", csv)
    assert proc.returncode == USAGE
    assert "not inputs" in proc.stderr


def test_stop_overrides_the_default_experiment(variant_fmu, tmp_path):
    out = tmp_path / "r.json"
    proc = run_check(variant_fmu("none"), "--stop", "0.3", "--checks", "simulate", "--json", out)
    assert proc.returncode == 0, proc.stdout
    doc = json.loads(out.read_text())
    assert "(--stop), 3 steps of 0.1 s (DefaultExperiment)" in doc["results"][0]["evidence"]
    assert doc["experiment"]["steps"] == 3


def test_without_a_c_compiler_the_c_host_is_skipped(variant_fmu, tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env["PATH"] = str(tmp_path)  # no cc, gcc or clang
    out = tmp_path / "r.json"
    proc = run_check(variant_fmu("none"), "--checks", "exit-c", "--repeat", "1", "--json", out, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r = json.loads(out.read_text())["results"][0]
    assert (r["status"], r["evidence"]) == ("SKIP", "no C compiler found (CC, cc, gcc, clang)")


def test_all_checks_every_fmu_of_the_fmu_folder(variant_fmu, tmp_path):
    folder = tmp_path / "fmus"
    folder.mkdir()
    for d in ("none", "undeclared"):
        (folder / variant_fmu(d).name).write_bytes(variant_fmu(d).read_bytes())
    out = tmp_path / "all.json"
    env = dict(os.environ, WAVE_NMPC_FMU_DIR=str(folder))
    proc = run_check("--all", "--checks", "validate,dependencies", "--json", out, env=env)
    assert proc.returncode == 1, proc.stdout
    doc = json.loads(out.read_text())
    assert [f["model"] for f in doc["fmus"]] == ["ChkGood", "ChkUndeclared"]
    assert doc["failures"] == 1
    table = proc.stdout.split("\n\n")[-1].splitlines()
    assert table[0].split() == ["ChkGood", "ChkUndeclared"]
    assert table[2].split() == ["dependencies", "PASS", "FAIL"]


def test_all_without_built_fmus_says_so(tmp_path):
    env = dict(os.environ, WAVE_NMPC_FMU_DIR=str(tmp_path))
    proc = run_check("--all", env=env)
    assert proc.returncode == USAGE and "python -m fmus build" in proc.stderr


def test_a_hung_child_is_killed_and_reported(tmp_path):
    from fmucheck import children
    rc, out, err, seconds = children._run(["sleep", "30"], tmp_path, children.child_env(), timeout=0.5)
    assert rc is None and seconds < 10
    c = children.Child(None, rc, "fmi2DoStep t = 0.3 h = 0.1", "", seconds)
    assert c.died() == "the process timed out during 'fmi2DoStep t = 0.3 h = 0.1'"


def test_an_unknown_check_is_a_usage_error(variant_fmu):
    proc = run_check(variant_fmu("none"), "--checks", "validate,speed")
    assert proc.returncode == USAGE and "unknown check(s) ['speed']" in proc.stderr


def test_an_fmu_in_c_passes_every_check(variant_dir, tmp_path):
    # Not a pythonfmu FMU: no Python in the FMU, none preloaded in the C host.
    import sys

    from fmucheck.children import c_compiler, fmi_headers

    from .variants import build_c_fmu
    if not sys.platform.startswith("linux") or c_compiler() is None or fmi_headers() is None:
        pytest.skip("needs Linux, a C compiler and FMPy's FMI headers")
    fmu = build_c_fmu(variant_dir)
    out = tmp_path / "c.json"
    proc = run_check(fmu, "--repeat", "2", "--json", out)
    doc = json.loads(out.read_text())
    assert set(statuses(doc).values()) == {"PASS"}, proc.stdout
    assert proc.returncode == 0
    ev = {r["check"]: r["evidence"] for r in doc["results"]}
    assert "libpython" not in ev["exit-c"]
    assert ev["fixed-parameter"].endswith("refused with Error")


def test_a_crash_is_a_finding_not_the_end(variant_fmu, tmp_path):
    # The FMU aborts its process in the step from t = 0.5 s: each check that gets there fails
    # naming the signal and the call, and the checker carries on to the next check.
    out = tmp_path / "r.json"
    proc = run_check(variant_fmu("abort_late"), "--checks", "simulate,state,validate", "--json", out)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    ev = {r["check"]: (r["status"], r["evidence"]) for r in json.loads(out.read_text())["results"]}
    assert ev["simulate"][0] == ev["state"][0] == "FAIL"
    assert "the process died (SIGABRT) during 'fmi2DoStep t = 0.5 h = 0.1'" in ev["simulate"][1]
    assert "SIGABRT" in ev["state"][1]
    assert ev["validate"][0] == "PASS"


def test_strict_counts_the_policy_checks(variant_fmu, tmp_path):
    out = tmp_path / "r.json"
    proc = run_check(variant_fmu("nan_raise"), "--checks", "nan-input,validate", "--strict", "--json", out)
    doc = json.loads(out.read_text())
    assert proc.returncode == 1 == doc["failures"] and doc["strict"], proc.stdout
    assert "[policy" not in proc.stdout


def test_every_check_says_what_it_is_grounded_on(variant_fmu):
    """An FMI 2.0 clause, or this project's policy (nan-input only); the help lists them, and
    a usage error exits with a code that no failure count gives."""
    from fmucheck.cli import MAX_FAILURES
    assert set(GROUNDS) == set(CHECKS)
    assert all(g.startswith(("FMI 2.0 ", "policy: ")) for g in GROUNDS.values())
    assert POLICY_CHECKS == ("nan-input",)
    assert USAGE > MAX_FAILURES
    proc = run_check("--help")
    assert proc.returncode == 0 and "[policy: a non-finite input is refused" in " ".join(proc.stdout.split())
    assert run_check(variant_fmu("none"), "--repeat", "0").returncode == USAGE
    assert run_check(variant_fmu("none"), "--no-such-option").returncode == USAGE


def test_the_checker_and_the_build_do_not_import_each_other():
    """The checker is a tool for any FMU: importing it brings in none of the models' package,
    and the build does not import the checker."""
    import subprocess
    import sys
    probe = ("import sys, importlib; importlib.import_module(sys.argv[1]); "
             "print(sorted({m.split('.')[0] for m in sys.modules} & {'components', 'fmucheck', 'orchestrator'}))")
    seen = {mod: subprocess.run([sys.executable, "-c", probe, mod], capture_output=True, text=True,
                                check=True).stdout.strip()
            for mod in ("fmucheck", "fmucheck.cli", "components.fmi.build")}
    assert seen == {"fmucheck": "['fmucheck']", "fmucheck.cli": "['fmucheck']",
                    "components.fmi.build": "['components']"}


@pytest.mark.parametrize("declared, status", [('("enable", "level")', "PASS"), ('("level",)', "FAIL")])
def test_dependencies_moves_boolean_and_integer_inputs_too(tmp_path, declared, status):
    """The flags FMU (tests/orchestrator/flags_fmu.py): x = level + enable, its Boolean and
    Integer inputs flipped and stepped; with enable left out of x's dependencies, the check
    finds it. The instances check moves them too."""
    from components.fmi import build

    from .conftest import ROOT

    src = (ROOT / "tests" / "orchestrator" / "flags_fmu.py").read_text()
    whole = 'depends_on=("enable", "level")'
    assert src.count(whole) == 1
    script = tmp_path / "flags_fmu.py"
    script.write_text(src.replace(whole, f"depends_on={declared}"))
    fmu = build.build("Flags", tmp_path, {"Flags": build.FmuSource("Flags", script)})
    out = tmp_path / "deps.json"
    run_check(fmu, "--checks", "dependencies,instances", "--json", out)
    result, instances = json.loads(out.read_text())["results"]
    assert result["status"] == status, result
    assert instances["status"] == "PASS" and "1 parameter and 2 inputs changed" in instances["evidence"], instances
    if status == "PASS":
        assert "2 inputs perturbed in turn: each of the 3 outputs that moved declares it" in result["evidence"]
    else:
        assert "x moved when enable was perturbed but does not declare it" in result["evidence"]
