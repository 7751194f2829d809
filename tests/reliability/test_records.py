"""The smaller faults of issue 23 (docs/reliability.md): each a named error or a correct
record: an interrupted run's time series is not "complete", a full disk leaves whole rows,
a vehicle below the seabed at t = 0 is a bad input, a folder given as an FMU, a name with a
NUL, numpy's warnings from a model."""
import json
import os
import signal
import subprocess
import sys

import pytest

from orchestrator import cli, observers
from orchestrator.run import run
from tests.orchestrator.helpers import load, scenario_text, write_scenario

from .conftest import ROOT
from .test_inprocess import SendSignal, disk_full_at_third_chunk, probe_scenario
from .test_bounds import scenario_with


def test_an_interrupted_runs_time_series_is_not_marked_complete(tmp_path, probe):
    from orchestrator.master import Master
    from orchestrator.system import build_system

    recorder = observers.Recorder(tmp_path / "out")
    result = Master(build_system(probe_scenario(tmp_path, probe), log=None)).run([recorder, SendSignal(signal.SIGTERM)])
    assert result.status == "interrupted"
    files = json.loads((tmp_path / "out" / "summary.json").read_text())["files"]
    assert files["timeseries"] == "timeseries.csv" and files["timeseries_rows"] == 4
    assert files["timeseries_complete"] is False          # it was true: the rows stop at t = 0.3 of 2 s


def test_a_disk_that_fills_up_inside_a_chunk_leaves_the_file_on_a_whole_row(tmp_path, probe, monkeypatch):
    """The writer gets half a row onto the disk before ENOSPC (as a real full disk does):
    the file is cut back to the last whole row and the summary counts those."""
    disk_full_at_third_chunk(monkeypatch, fitted="2.0000000000000004,1.234")
    out = tmp_path / "out"
    outcome = run(probe_scenario(tmp_path, probe, stop=10.0), out_dir=out)
    assert outcome.result.status == "failed" and outcome.exit_code == 1
    text = (out / "timeseries.partial.csv").read_text()
    lines = text.splitlines()
    assert text.endswith("\n") and len(lines) == 41
    assert {line.count(",") for line in lines} == {lines[0].count(",")}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["files"]["timeseries_rows"] == 40 and summary["files"]["timeseries_complete"] is False


def test_a_vehicle_below_the_seabed_at_the_start_is_a_bad_input(tmp_path, fmu_dir, capsys):
    """The wave field refuses the vehicle's initial depth (8 m in 5 m of water) at t = 0,
    before any step: exit 2 with the summary's phase "initialisation" (it was 1). The water
    depth is the WaveField's own parameter here: a geometry.water_depth the mission does not
    fit above is refused earlier, with the scenario (tests/orchestrator/test_mission.py)."""
    text = (ROOT / "scenarios" / "cpd_W1.toml").read_text()
    path = tmp_path / "seabed.toml"
    path.write_text(text.replace('fmu = "WaveField"', 'fmu = "WaveField"\nparameters = { water_depth = 5.0 }')
                    .replace("stop = 600.0", "stop = 1.0").replace("warmup = 300.0", "warmup = 0.6"))
    assert cli.main(["run", str(path), "--quiet", "--out", str(tmp_path / "out"), "--fmu-dir", str(fmu_dir)]) == 2
    err = capsys.readouterr().err
    assert "run failed: waves (FMU WaveField) failed at t = 0 s" in err and "is below the seabed" in err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["failed_phase"] == "initialisation"


def test_a_folder_given_as_an_fmu_is_a_named_error(tmp_path, capsys):
    path = write_scenario(tmp_path, scenario_text({"a": "./"}))
    assert cli.main(["run", str(path), "--quiet", "--out", str(tmp_path / "out")]) == 2
    assert f"error: fmus.a: './' is a folder ({tmp_path}), not an FMU file" in capsys.readouterr().err


def test_a_scenario_name_with_a_nul_is_a_named_error(tmp_path, probe, capsys):
    path = write_scenario(tmp_path, scenario_text({"a": probe}, name="a\\u0000b"))
    assert cli.main(["run", str(path), "--quiet"]) == 2
    assert "name must be a non-empty string usable as a folder name" in capsys.readouterr().err
    assert not (tmp_path / "results").exists()


@pytest.mark.slow
def test_numpys_warnings_in_a_model_become_notes_not_raw_lines(tmp_path, fmu_dir):
    """A JONSWAP sea of Hs = 1e100 m: the load's square overflows in WaveField's model. The
    warning is printed once as a named line and kept in the summary's notes (a fresh
    process: Python shows a warning once per location and process)."""
    path = scenario_with(tmp_path, "cpd_W1", "waves", 'sea_state = "JONSWAP", Hs = 1e100')
    path.write_text(path.read_text().replace("stop = 600.0", "stop = 1.0").replace("warmup = 300.0", "warmup = 0.6"))
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--quiet", "--out",
                           str(tmp_path / "out"), "--fmu-dir", str(fmu_dir)], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert proc.returncode == 1, proc.stderr          # the vehicle refuses the infinite load
    note = "python: RuntimeWarning: overflow encountered in multiply (waves/loads.py:"
    assert f"warning: {note}" in proc.stderr
    assert ": RuntimeWarning:" not in proc.stderr.replace(f"warning: python: RuntimeWarning:", "")   # no raw line
    assert any(n.startswith(note) for n in json.loads((tmp_path / "out" / "summary.json").read_text())["notes"])
