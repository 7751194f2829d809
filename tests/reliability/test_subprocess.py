"""Faults of a real ``python -m orchestrator run`` process (docs/reliability.md): SIGTERM,
SIGINT and SIGKILL mid-run, a full disk (a tiny tmpfs), a file-size limit (RLIMIT_FSIZE),
a read-only folder (a read-only tmpfs mount), a study interrupted with Ctrl-C, temporary
files after a study. The runs are the paper's C-PD scenario (600 s, a few seconds)."""
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import ROOT

pytestmark = pytest.mark.slow   # real runs in subprocesses, a study interrupted

CPD = ROOT / "scenarios" / "cpd_W1.toml"


def start(fmu_dir, out, scenario=CPD, env=None, preexec_fn=None, **kwargs):
    cmd = [sys.executable, "-m", "orchestrator", "run", str(scenario), "--quiet", "--out", str(out),
           "--fmu-dir", str(fmu_dir)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env={**os.environ, **(env or {})}, preexec_fn=preexec_fn, **kwargs)


def wait_for_rows(path: Path, rows: int, proc, timeout=120.0) -> None:
    """Until ``path`` holds at least ``rows`` data rows (the run is going)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"the run ended early: {proc.communicate()}")
        try:
            if path.read_bytes().count(b"\n") > rows:
                return
        except FileNotFoundError:
            pass
        time.sleep(0.02)
    raise AssertionError(f"{path} did not reach {rows} rows")


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def an_older_complete_run(out: Path) -> None:
    out.mkdir(parents=True)
    (out / "timeseries.csv").write_text("time,x\n0,1\n")
    (out / "summary.json").write_text(json.dumps({"status": "ok", "name": "older"}))


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_mid_run_writes_everything_recorded_and_exits_128_plus_it(tmp_path, fmu_dir, sig, code):
    out = tmp_path / "out"
    an_older_complete_run(out)
    proc = start(fmu_dir, out)
    wait_for_rows(out / "timeseries.partial.csv", 200, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    s = summary(out)
    assert s["status"] == "interrupted" and s["signal"] == sig
    assert s["message"].startswith(f"interrupted by {signal.Signals(sig).name} at t = ")
    assert f"{s['message']}; the results up to then are written" in err
    assert "Traceback" not in err and s["failed_instance"] is None
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert len(rows) - 1 == s["samples"] == s["steps_done"] + 1 and 200 < s["samples"] < 6001
    assert not (out / "timeseries.partial.csv").exists() and s["files"]["timeseries_complete"] is False
    assert {p.name for p in out.iterdir()} == {"summary.json", "timeseries.csv"}


def test_sigint_while_the_nmpc_solves_stops_the_run_between_steps(tmp_path, fmu_dir):
    """Most of an NMPC run's time is inside IPOPT (CasADi checks for Ctrl-C there): the
    run still stops between two steps, with no FMU failing."""
    out = tmp_path / "out"
    proc = start(fmu_dir, out, scenario=ROOT / "scenarios" / "nmpc_W1.toml")
    wait_for_rows(out / "timeseries.partial.csv", 100, proc, timeout=300)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    s = summary(out)
    assert s["status"] == "interrupted" and s["failed_instance"] is None
    assert all(m["status"] not in ("Error", "Fatal") for ms in s["logs"].values() for m in ms)
    assert len((out / "walltime.csv").read_text().splitlines()) == s["samples"] + 1
    assert not (out / "walltime.partial.csv").exists()


def test_sigkill_mid_run_leaves_the_rows_so_far_and_a_folder_marked_running(tmp_path, fmu_dir):
    out = tmp_path / "out"
    an_older_complete_run(out)
    proc = start(fmu_dir, out)
    wait_for_rows(out / "timeseries.partial.csv", 300, proc)
    proc.kill()
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    s = summary(out)
    assert s["status"] == "running" and s["name"] == "cpd_W1"
    assert not (out / "timeseries.csv").exists(), "the older run's time series must not look current"
    lines = (out / "timeseries.partial.csv").read_text().splitlines()
    assert lines[0].startswith("time,vehicle.eta.x") and len(lines) > 300
    # every complete line is a complete row (flushed in whole chunks of rows)
    width = lines[0].count(",")
    assert all(line.count(",") == width for line in lines[:-1])


def test_the_extraction_folder_of_a_killed_run_is_removed_by_the_next_run(tmp_path, fmu_dir):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "out"
    proc = start(fmu_dir, out, env={"TMPDIR": str(tmp)})
    wait_for_rows(out / "timeseries.partial.csv", 50, proc)
    proc.kill()
    proc.communicate(timeout=60)
    (left,) = [p.name for p in tmp.iterdir()]
    assert left.startswith(f"wave_nmpc_fmus_{proc.pid}_")
    again = start(fmu_dir, tmp_path / "again", env={"TMPDIR": str(tmp)})
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert list(tmp.iterdir()) == []


def test_a_disk_that_fills_up_mid_run_is_a_named_error_with_the_summary_written(tmp_path, fmu_dir, tmpfs):
    """A real full disk: a 6 MB tmpfs (the preflight estimate of this run, 5 MB, fits), filled
    by another file once the run is going."""
    disk = tmpfs("6m")
    out = disk / "out"
    proc = start(fmu_dir, out)
    wait_for_rows(out / "timeseries.partial.csv", 100, proc)
    with open(disk / "filler", "wb") as f:
        try:
            while True:
                f.write(b"\0" * 65536)
        except OSError:
            pass
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    assert f"run failed: out of space writing {out / 'timeseries.partial.csv'}: No space left on device" in err
    assert "Traceback" not in err
    s = summary(out)      # written in the space of the reserve file
    assert s["status"] == "failed" and s["files"]["timeseries"] == "timeseries.partial.csv"
    assert s["files"]["timeseries_complete"] is False and s["files"]["timeseries_rows"] >= 100
    assert not (out / "timeseries.csv").exists()
    text = (out / "timeseries.partial.csv").read_text()      # cut back to its last whole row
    lines = text.splitlines()
    assert text.endswith("\n") and len(lines) == s["files"]["timeseries_rows"] + 1
    assert {line.count(",") for line in lines} == {lines[0].count(",")}


def test_a_disk_too_small_for_the_run_is_refused_before_it_starts(tmp_path, fmu_dir, tmpfs):
    disk = tmpfs("2m")
    proc = start(fmu_dir, disk / "out")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert "error: results folder" in err and "not enough space for the run's results" in err
    assert not (disk / "out" / "summary.json").exists()


def test_a_read_only_folder_is_refused_before_the_run_starts(tmp_path, fmu_dir, tmpfs):
    disk = tmpfs("1m", read_only=True)
    proc = start(fmu_dir, disk / "out")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert f"error: results folder {disk / 'out'} is not writable: Read-only file system" in err


def test_a_file_size_limit_below_the_time_series_is_refused_before_the_run_starts(tmp_path, fmu_dir):
    limit = 1 << 20       # the FMUs' extraction (0.35 MB files) fits, the 2.6 MB time series not

    def limited():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    proc = start(fmu_dir, tmp_path / "out", preexec_fn=limited)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    assert f"the file-size limit (ulimit -f) of {limit} bytes is below the time series" in err


STUDY = """name = "mini"
[study]
cases = ["W1"]
seeds = 3
workers = 2
[study.controllers]
cpd = "{scenarios}/cpd_{{case}}.toml"
"""


def _run_in_progress(tmp: Path, key: str):
    """The time series being written by the study's run ``key`` (in its worker's scratch
    folder, orchestrator/study/worker.py, whose task.json names the run), once it is going."""
    for task in tmp.glob("wave_nmpc_run_*/task.json"):
        try:
            if json.loads(task.read_text())["key"] == key:
                return task.parent / "run" / "timeseries.partial.csv"
        except (OSError, ValueError, KeyError):
            pass
    return None


def _wait_for_a_run(tmp: Path, proc, key="cpd_W1_seed0", rows=100, timeout=300):
    """Until the run ``key`` has written ``rows`` rows: the run the test then stops (on a
    loaded machine the other worker's run may be going long before it)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()[1]
        f = _run_in_progress(tmp, key)
        try:
            if f is not None and f.read_text().count("\n") > rows:
                return f
        except OSError:
            pass
        time.sleep(0.2)
    raise AssertionError(f"the study's run {key} did not start")


def test_ctrl_c_in_a_study_records_the_runs_in_progress_as_interrupted(tmp_path, fmu_dir):
    path = tmp_path / "study.toml"
    path.write_text(STUDY.format(scenarios=ROOT / "scenarios"))
    out = tmp_path / "study"
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(path), "--out", str(out),
                             "--fmu-dir", str(fmu_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT, env={**os.environ, "TMPDIR": str(tmp)}, start_new_session=True,
                            # as a background job of a script has it: SIGINT ignored, and still
                            # `kill -INT` stops the study
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    _wait_for_a_run(tmp, proc)
    os.killpg(proc.pid, signal.SIGINT)      # Ctrl-C: the whole process group
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    runs = {r["key"]: r for r in json.loads((out / "study.json").read_text())["runs"]}
    # The costliest first, the two workers each on one: seed0 and seed1 were in progress.
    assert runs["cpd_W1_seed0"]["status"] == "interrupted"
    assert "interrupted by SIGTERM at t = " in runs["cpd_W1_seed0"]["message"]   # stopped between steps
    assert runs["cpd_W1_seed2"]["status"] == "not run"                            # never started
    assert all(r["status"] in ("interrupted", "not run") for r in runs.values())
    assert not (out / "runs" / "cpd_W1_seed0").exists(), "a run stopped half-way is not kept"
    assert list(tmp.iterdir()) == [], "no temporary files are left"


def test_sigterm_to_a_study_stops_it_like_ctrl_c_and_exits_143(tmp_path, fmu_dir):
    path = tmp_path / "study.toml"
    path.write_text(STUDY.format(scenarios=ROOT / "scenarios"))
    out = tmp_path / "study"
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(path), "--out", str(out),
                             "--fmu-dir", str(fmu_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT, env={**os.environ, "TMPDIR": str(tmp)})
    _wait_for_a_run(tmp, proc)
    proc.terminate()                         # the study's own process only
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 143, err
    assert "interrupted by SIGTERM: no further run started" in err
    runs = {r["key"]: r for r in json.loads((out / "study.json").read_text())["runs"]}
    assert runs["cpd_W1_seed0"]["status"] == "interrupted"
    assert "failed" not in {r["status"] for r in runs.values()}
    assert list(tmp.iterdir()) == [], "no temporary files are left (SIGTERM used to leave them)"


def test_a_study_leaves_no_temporary_files(tmp_path, fmu_dir):
    path = tmp_path / "study.toml"
    path.write_text(STUDY.format(scenarios=ROOT / "scenarios").replace("seeds = 3", "seeds = 2")
                    + "[study.experiment]\nstop = 40.0\nwarmup = 20.0\n")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--out", str(tmp_path / "s"),
                           "--fmu-dir", str(fmu_dir), "--quiet"], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "TMPDIR": str(tmp)}, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert list(tmp.iterdir()) == []
