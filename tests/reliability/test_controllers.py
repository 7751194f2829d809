"""Silent wrong values and reproducibility with the project's controllers
(docs/reliability.md): the NMPC's horizon against the predictor's, a preview that is never
(or not always) valid, byte-identical NMPC reruns with the solve times in their own file,
the codegen fallback warning on the console."""
import json
import os
import re
import subprocess
import sys

import pytest

from orchestrator import scenario as sc
from orchestrator.system import SystemError_, build_system

from .conftest import ROOT

SCENARIOS = ROOT / "scenarios"


def variant(tmp_path, name, replacements, filename=None):
    text = (SCENARIOS / name).read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / (filename or name)
    path.write_text(text)
    return path


def short(stop, warmup):
    return [("stop = 600.0", f"stop = {stop}"), ("warmup = 300.0", f"warmup = {warmup}")]


def cli(args, env=None, timeout=600):
    return subprocess.run([sys.executable, "-m", "orchestrator", "run", *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT, env={**os.environ, **(env or {})}, timeout=timeout)


def test_an_nmpc_horizon_longer_than_the_predictors_is_refused_before_any_step(tmp_path, fmu_dir):
    path = variant(tmp_path, "nmpc_W1.toml", [('fmu = "NMPC"', 'fmu = "NMPC"\nparameters = { N = 30 }')])
    with pytest.raises(SystemError_, match=r"has the horizon N = 30 but dswp \(FMU DSWP\), which feeds its "
                                           r"tau_pred, predicts only N = 20 steps: rows 21..30 would be zero"):
        build_system(sc.load(path), fmu_dir=fmu_dir, log=None)
    proc = cli([path, "--fmu-dir", fmu_dir, "--out", tmp_path / "out"])
    assert proc.returncode == 2 and "error: connection" in proc.stderr
    assert not (tmp_path / "out").exists()
    # equal horizons (or a longer prediction) are fine
    ok = variant(tmp_path, "nmpc_W1.toml", [('fmu = "NMPC"', 'fmu = "NMPC"\nparameters = { N = 15 }')], "ok.toml")
    build_system(sc.load(ok), fmu_dir=fmu_dir, log=None)


@pytest.mark.slow
@pytest.mark.parametrize("distance, why", [(0.0, "buoy at the vehicle"), (-50.0, "buoy behind the vehicle"),
                                           (5000.0, "buoy 5 km away")])
def test_a_preview_never_valid_in_the_mission_says_so_in_the_summary_and_on_the_console(tmp_path, fmu_dir,
                                                                                       distance, why):
    path = variant(tmp_path, "ff_W1.toml", short(75.0, 65.0) + [("buoy_distance = 50.0",
                                                                  f"buoy_distance = {distance}")])
    proc = cli([path, "--fmu-dir", fmu_dir, "--out", tmp_path / "out", "--quiet"])
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    note = ("preview: dswp.preview_valid was never 1 in the mission window [65, 75] s: the controller ran "
            "without wave preview for the whole mission")
    assert note in s["notes"], (why, s["notes"])
    assert s["metrics"]["preview_valid_fraction"] == {"dswp.preview_valid": 0.0}
    assert f"warning: {note}" in proc.stderr


@pytest.mark.slow
def test_a_preview_valid_on_part_of_the_mission_says_how_much(tmp_path, fmu_dir):
    # the 60 s record fills at t = 60 s: a mission from 50 s has no preview at first
    path = variant(tmp_path, "ff_W1.toml", short(74.0, 50.0))
    proc = cli([path, "--fmu-dir", fmu_dir, "--out", tmp_path / "out", "--quiet"])
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    (note,) = [n for n in s["notes"] if n.startswith("preview:")]
    assert re.fullmatch(r"preview: dswp.preview_valid was 1 on only \d+\.\d % of the mission window \[50, 74\] s "
                        r"\(first at t = [\d.]+ s\)", note), note
    assert 0.0 < s["metrics"]["preview_valid_fraction"]["dswp.preview_valid"] < 1.0
    assert f"warning: {note}" in proc.stderr


@pytest.mark.slow
def test_a_preview_valid_over_the_whole_mission_has_no_note(tmp_path, fmu_dir):
    path = variant(tmp_path, "ff_W1.toml", short(75.0, 65.0))
    assert cli([path, "--fmu-dir", fmu_dir, "--out", tmp_path / "out", "--quiet"]).returncode == 0
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert not [n for n in s["notes"] if n.startswith("preview:")]
    assert s["metrics"]["preview_valid_fraction"] == {"dswp.preview_valid": 1.0}


@pytest.mark.slow
def test_nmpc_reruns_are_byte_identical_and_the_solve_times_have_their_own_file(tmp_path, fmu_dir):
    path = variant(tmp_path, "nmpc_W1.toml", short(64.0, 60.0))
    for out in ("a", "b"):
        proc = cli([path, "--fmu-dir", fmu_dir, "--out", tmp_path / out, "--quiet"])
        assert proc.returncode == 0, proc.stderr
    a, b = (tmp_path / "a" / "timeseries.csv").read_bytes(), (tmp_path / "b" / "timeseries.csv").read_bytes()
    assert a == b
    header = a.decode().splitlines()[0].split(",")
    assert "controller.stats.solve_time" not in header and "controller.stats.iterations" in header
    wall = (tmp_path / "a" / "walltime.csv").read_text().splitlines()
    assert wall[0] == "time,controller.stats.solve_time" and len(wall) == len(a.decode().splitlines())
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["files"]["walltime"] == "walltime.csv" and "solve_time" in s["metrics"]["solver"]


@pytest.mark.slow
def test_the_codegen_fallback_warning_is_printed(tmp_path, fmu_dir):
    path = variant(tmp_path, "nmpc_W1.toml", [("stop = 600.0", "stop = 0.8"), ("warmup = 300.0", "warmup = 0.0")])
    proc = cli([path, "--fmu-dir", fmu_dir, "--out", tmp_path / "out", "--quiet"],
               env={"CC": "/nonexistent/cc"})
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"warning: controller: NMPC: .*virtual machine.*no C compiler found", proc.stderr), proc.stderr
