"""One owner per results folder (docs/reliability.md, "Disks and folders"): real
``python -m orchestrator`` processes on one folder; the second is refused with exit 2 before
it writes anything, and the folder is free again when the first ends, however it ends."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from orchestrator import cli
from orchestrator.locks import FolderBusy, FolderLock

from .conftest import ROOT
from .test_subprocess import CPD, STUDY, start, wait_for_rows


def folder_bytes(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and p.name != ".lock"}


@pytest.mark.slow
def test_a_second_run_into_a_folder_in_use_is_refused_and_the_first_keeps_its_results(tmp_path, fmu_dir):
    out = tmp_path / "out"
    first = start(fmu_dir, out)
    wait_for_rows(out / "timeseries.partial.csv", 50, first)
    before = json.loads((out / "summary.json").read_text())
    second = start(fmu_dir, out, scenario=ROOT / "scenarios" / "ff_W1.toml")
    _, err = second.communicate(timeout=300)
    assert second.returncode == 2, err
    assert f"error: results folder {out} is in use by another run or study (pid {first.pid} " in err
    assert "choose another --out" in err and "Traceback" not in err
    assert json.loads((out / "summary.json").read_text()) == before      # untouched: still the first's
    first.send_signal(signal.SIGTERM)
    _, err = first.communicate(timeout=120)
    assert first.returncode == 143, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["name"] == "cpd_W1" and summary["status"] == "interrupted"
    assert (out / "timeseries.csv").read_text().startswith("time,vehicle.eta.x")
    assert not (out / ".lock").exists()


@pytest.mark.slow
def test_the_folder_of_a_run_killed_with_sigkill_is_free_at_once(tmp_path, fmu_dir):
    """The operating system releases the lock of a dead process: the next run takes the
    folder (what a rerun or a resumed study needs)."""
    out = tmp_path / "out"
    first = start(fmu_dir, out)
    wait_for_rows(out / "timeseries.partial.csv", 50, first)
    first.kill()
    first.communicate(timeout=60)
    assert (out / ".lock").exists()                   # left behind, but not held
    again = start(fmu_dir, out)
    deadline = time.monotonic() + 120
    while json.loads((out / "summary.json").read_text()).get("pid") != again.pid:   # it took the folder
        assert again.poll() is None and time.monotonic() < deadline, again.communicate()
        time.sleep(0.05)
    again.send_signal(signal.SIGTERM)
    _, err = again.communicate(timeout=120)
    assert again.returncode == 143, err


def test_a_study_into_a_folder_a_run_holds_is_refused_before_it_writes_anything(tmp_path, fmu_dir):
    """The lock of a process that holds the folder (here a plain holder process) refuses a
    study before its FMUs are built or its cluster started; the folder stays as it was."""
    out = tmp_path / "study"
    out.mkdir()
    (out / "study.json").write_text('{"an": "older study"}\n')
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from orchestrator.locks import FolderLock; "
                               f"FolderLock({str(out)!r}).acquire(); print('held', flush=True); time.sleep(120)"],
                              cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        before = folder_bytes(out)
        path = tmp_path / "study.toml"
        path.write_text(STUDY.format(scenarios=ROOT / "scenarios"))
        proc = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--out", str(out),
                               "--fmu-dir", str(fmu_dir)], capture_output=True, text=True, cwd=ROOT, timeout=300)
        assert proc.returncode == 2, proc.stderr
        assert f"error: study folder {out} is in use by another run or study (pid {holder.pid} " in proc.stderr
        assert folder_bytes(out) == before and sorted(p.name for p in out.iterdir()) == [".lock", "study.json"]
    finally:
        holder.kill()
        holder.wait()


def test_two_owners_in_one_process_exclude_each_other_and_the_file_goes_with_the_last(tmp_path):
    with FolderLock(tmp_path / "x"):
        with pytest.raises(FolderBusy, match=rf"results folder {tmp_path / 'x'} is in use .*pid {os.getpid()} "):
            FolderLock(tmp_path / "x").acquire()
    assert not (tmp_path / "x" / ".lock").exists()
    with FolderLock(tmp_path / "x"):                  # free again
        pass


def test_a_report_is_not_written_into_a_study_folder_in_use(tmp_path, capsys):
    from orchestrator.study import report

    (tmp_path / "study.json").write_text("{}")
    with FolderLock(tmp_path, "study folder"):
        assert report.main([str(tmp_path)]) == 2
    assert f"error: study folder {tmp_path} is in use by another run or study" in capsys.readouterr().err


def test_a_run_refused_by_the_lock_exits_2_through_the_command_line(tmp_path, probe, capsys):
    from tests.orchestrator.helpers import scenario_text, write_scenario

    path = write_scenario(tmp_path, scenario_text({"a": probe}))
    with FolderLock(tmp_path / "out"):
        assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "is in use by another run or study" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == []
