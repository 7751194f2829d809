"""Signals from the command line's first line to its last (docs/reliability.md, "Interruption
and kills"): deferred until everything is written, a complete run never reported as not
started, a run stuck inside an FMU call ended within two seconds of a repeated Ctrl-C with
everything written. Real ``python -m orchestrator`` processes; the signal is sent at a known
point by an import hook (tests/reliability/signal_at_import.py) or by the test."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from orchestrator import signals
from tests.orchestrator.helpers import scenario_text, write_scenario

from .conftest import ROOT
from .test_subprocess import wait_for_rows

HOOK = ROOT / "tests" / "reliability" / "signal_at_import.py"


def probe_scenario(tmp_path, probe, stop=1.0, params="{ rate = 1.0 }"):
    return write_scenario(tmp_path, scenario_text({"a": probe}, experiment=f"stop = {stop}",
                                                  params={"a": params}))


def cli(tmp_path, args, hook=None, env=None):
    """``python -m orchestrator ARGS``; with ``hook = (module, signal)`` that signal is sent to
    the process when the module is first imported."""
    cmd = [sys.executable, str(HOOK), hook[0], str(int(hook[1])), *args] if hook else \
        [sys.executable, "-m", "orchestrator", *args]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "TMPDIR": str(tmp_path / "tmp"), **(env or {})})


@pytest.fixture
def tmp(tmp_path):
    (tmp_path / "tmp").mkdir()
    return tmp_path


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_while_the_figures_are_imported_leaves_a_complete_run_with_its_figures(tmp, probe, sig, code):
    """The window of the issue: after the last step, while ``orchestrator.figures`` (and
    matplotlib) is imported; SIGTERM used to kill the run with no figures and SIGINT to
    print "nothing was simulated" for a complete run."""
    out = tmp / "out"
    proc = cli(tmp, ["run", str(probe_scenario(tmp, probe)), "--out", str(out), "--quiet"],
               hook=("orchestrator.figures", sig))
    stdout, err = proc.communicate(timeout=300)
    assert proc.returncode == code, err
    assert f"{signal.Signals(sig).name} arrived after the last step: the run is complete" in err
    assert "nothing was simulated" not in err and "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["steps_done"] == 10     # written before the signal
    assert {p.name for p in out.iterdir()} == {"summary.json", "timeseries.csv", "trajectory.png", "errors.png"} \
        or {p.name for p in out.iterdir()} == {"summary.json", "timeseries.csv"}   # no pose: no figures
    assert list((tmp / "tmp").iterdir()) == []


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_while_the_command_line_imports_is_a_message_not_a_traceback(tmp, probe, sig, code):
    out = tmp / "out"
    proc = cli(tmp, ["run", str(probe_scenario(tmp, probe)), "--out", str(out)], hook=("orchestrator.cli", sig))
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    assert f"interrupted by {signal.Signals(sig).name} before anything was written; nothing was done" in err
    assert not out.exists()


@pytest.mark.slow
def test_a_run_stuck_inside_an_fmu_call_ends_on_a_repeated_ctrl_c_with_everything_written(tmp, probe):
    """The probe's do_step never returns from t = 3 s (mode "hang"): the first Ctrl-C cannot
    stop the run between steps; the second ends it from the master's watchdog (within
    signals.REPEAT_GRACE = 1 s) with the 31 rows recorded written, the summary saying where it
    was stuck, no extraction folder and no lock left."""
    out = tmp / "out"
    path = probe_scenario(tmp, probe, stop=10.0, params='{ fail_at = 3.0, fail_mode = "hang", rate = 1.0 }')
    proc = cli(tmp, ["run", str(path), "--out", str(out), "--quiet"])
    wait_for_rows(out / "timeseries.partial.csv", 20, proc)      # flushed at t = 2 s
    time.sleep(1.0)                                              # now inside the stuck call
    proc.send_signal(signal.SIGINT)
    time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == signal.SIGINT
    assert summary["message"].startswith("interrupted by SIGINT at t = 3 s: a (FMU Probe) did not return "
                                         "within 1 s of the repeated signal")
    assert f"{summary['message']}; the results up to then are written" in err
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert len(rows) == 1 + 31 and rows[-1].startswith("3,")     # t = 0 .. 3 s
    assert summary["files"]["timeseries_rows"] == 31
    assert {p.name for p in out.iterdir()} == {"summary.json", "timeseries.csv"}
    assert list((tmp / "tmp").iterdir()) == []


def test_the_watchdog_fires_after_the_grace_of_the_first_signal_and_sooner_on_a_repeat():
    """In-process, with short graces: the watchdog sees the signals through the wakeup fd,
    also while the main thread is busy (here: sleeping in C)."""
    fired = []
    done = threading.Event()

    def fire(signum, repeated):
        fired.append((signum, repeated))
        done.set()

    with signals.deferred() as caught:
        dog = signals.Watchdog(fire, first_grace=0.3, repeat_grace=0.05)
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            assert done.wait(10)
            assert fired[0] == (signal.SIGTERM, False)
            done.clear()
            os.kill(os.getpid(), signal.SIGINT)
            assert done.wait(10)
            assert fired[-1] == (signal.SIGTERM, True)       # the first signal is the one named
        finally:
            dog.stop()
    assert caught[0] == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_a_repeated_signal_before_anything_is_written_raises_and_after_commit_is_deferred():
    with signals.deferred(raise_on_repeat=True) as caught:
        os.kill(os.getpid(), signal.SIGINT)
        assert caught[0] == signal.SIGINT and signals.pending() == signal.SIGINT
        with pytest.raises(signals.Interrupted) as info:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.1)
        assert info.value.signal == signal.SIGTERM
        signals.commit()
        os.kill(os.getpid(), signal.SIGTERM)                 # deferred now
        with pytest.raises(signals.Interrupted):
            signals.check()
