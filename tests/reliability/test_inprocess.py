"""Bad inputs and faults handled in-process (docs/reliability.md): each test is a row of
the table there."""
import errno
import json
import os
import signal
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator import cli, master as master_mod, observers, run as run_mod
from orchestrator import scenario as sc
from orchestrator import study as study_mod
from orchestrator.master import Master, Observer
from orchestrator.run import run
from orchestrator.system import SystemError_, build_system
from tests.orchestrator.helpers import load, scenario_text, write_scenario

RECORD = '[output]\nrecord = ["a.r", "a.s"]'


def probe_scenario(tmp_path, probe, stop=2.0, params="{ rate = 1.0 }"):
    return load(tmp_path, {"a": probe}, params={"a": params}, experiment=f"stop = {stop}", extra=RECORD)


class SendSignal(Observer):
    """Sends ``sig`` to this process at communication point ``at``."""

    def __init__(self, sig, at=3):
        self.sig, self.at = sig, at

    def on_step(self, k, t, values):
        if k == self.at:
            os.kill(os.getpid(), self.sig)


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_the_run_between_steps_and_restores_the_handlers(tmp_path, probe, sig, code):
    before = signal.getsignal(sig)
    s = probe_scenario(tmp_path, probe)
    metrics = observers.Metrics()
    recorder = observers.Recorder(tmp_path / "out", metrics)
    result = Master(build_system(s, log=None)).run([metrics, recorder, SendSignal(sig)])
    assert signal.getsignal(sig) is before
    assert result.status == "interrupted" and result.signal == sig and result.failed_instance is None
    assert result.message == f"interrupted by {signal.Signals(sig).name} at t = 0.3 s"
    assert result.steps == 3 and result.samples == 4
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == sig
    rows = (tmp_path / "out" / "timeseries.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 and not (tmp_path / "out" / "timeseries.partial.csv").exists()
    outcome = run_mod.Outcome(result, tmp_path / "out", summary)
    assert outcome.exit_code == code


class Peek(Observer):
    """What the results folder holds while the run is going (at point ``at``)."""

    def __init__(self, folder, at):
        self.folder, self.at, self.seen = Path(folder), at, None

    def on_step(self, k, t, values):
        if k == self.at:
            self.seen = {p.name: p.read_bytes() for p in self.folder.iterdir()}


def test_the_folder_is_marked_running_and_stale_results_removed_at_the_start(tmp_path, probe):
    out = tmp_path / "out"
    s = probe_scenario(tmp_path, probe, stop=10.0)
    assert run(s, out_dir=out).ok
    (out / "trajectory.png").write_bytes(b"an older run's figure")
    assert {p.name for p in out.iterdir()} == {"timeseries.csv", "summary.json", "trajectory.png"}
    peek = Peek(out, at=45)
    recorder = observers.Recorder(out, flush_seconds=2.0)
    Master(build_system(s, log=None)).run([recorder, peek])
    assert "timeseries.csv" not in peek.seen and "trajectory.png" not in peek.seen
    running = json.loads(peek.seen["summary.json"])
    assert running["status"] == "running" and "timeseries.partial.csv" in running["message"]
    # streamed: the rows up to the last flush (every 2 s = 20 rows) are on disk
    lines = peek.seen["timeseries.partial.csv"].decode().splitlines()
    assert len(lines) - 1 == 40
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"


def test_streaming_keeps_the_format_byte_for_byte(tmp_path, probe):
    s = probe_scenario(tmp_path, probe, stop=7.3)
    recorder = observers.Recorder(tmp_path / "a", flush_seconds=0.35)
    Master(build_system(s, log=None)).run([recorder])
    streamed = (tmp_path / "a" / "timeseries.csv").read_bytes()
    recorder.write_csv(tmp_path / "whole.csv")     # all rows written at once, as before
    assert streamed == (tmp_path / "whole.csv").read_bytes()
    header = streamed.decode().splitlines()[0]
    assert header == "time,a.r.v,a.s.a,a.s.b"


def disk_full_at_third_chunk(monkeypatch, fitted: str = "") -> None:
    """The time-series writer fails with ENOSPC on its third chunk, after writing ``fitted``
    (the part of it that got onto the disk, as a real full disk does)."""
    real, calls = np.savetxt, []

    def savetxt(f, *args, **kwargs):
        calls.append(1)
        if len(calls) >= 3:
            if fitted:
                f.write(fitted)
                f.flush()
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(f, *args, **kwargs)
    monkeypatch.setattr(observers.np, "savetxt", savetxt)


def test_running_out_of_space_mid_run_is_a_named_error_with_the_partial_file_marked(tmp_path, probe, monkeypatch):
    """The writer is monkeypatched to fail with ENOSPC on its third chunk (the subprocess
    variant on a real full tmpfs is in test_subprocess.py)."""
    disk_full_at_third_chunk(monkeypatch)
    out = tmp_path / "out"
    outcome = run(probe_scenario(tmp_path, probe, stop=10.0), out_dir=out)
    assert outcome.result.status == "failed" and outcome.exit_code == 1
    assert outcome.result.message.startswith(f"out of space writing {out / 'timeseries.partial.csv'}")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "out of space" in summary["output_error"]
    assert summary["files"] == {"timeseries": "timeseries.partial.csv", "timeseries_rows": 40,
                                "timeseries_complete": False, "walltime": None}
    assert not (out / "timeseries.csv").exists()
    assert len((out / "timeseries.partial.csv").read_text().splitlines()) == 41
    assert not (out / observers.RESERVE).exists()


def test_an_unwritable_results_folder_is_refused_before_any_fmu_is_instantiated(tmp_path, probe, monkeypatch, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setattr(master_mod, "_Slave", None)   # instantiating would raise TypeError
    path = write_scenario(tmp_path, scenario_text({"a": probe}, experiment="stop = 1.0"))
    assert cli.main(["run", str(path), "--out", str(blocker / "out"), "--quiet"]) == 2
    assert "error: results folder" in capsys.readouterr().err


def test_a_run_too_large_to_record_is_refused_before_any_fmu_is_instantiated(tmp_path, probe, monkeypatch):
    monkeypatch.setattr(master_mod, "_Slave", None)
    s = load(tmp_path, {"a": probe}, experiment="stop = 100000000.0\nstep = 0.5")
    with pytest.raises(sc.ScenarioError, match=r"200000000 steps of 0.5 s need about .* GB of memory"):
        run(s, out_dir=tmp_path / "out")
    with pytest.raises(sc.ScenarioError, match=r"steps; at most 1000000000 are allowed"):
        load(tmp_path, {"a": probe}, experiment="stop = 1e300\nstep = 1e-300")
    with pytest.raises(sc.ScenarioError, match=r"steps; at most 1000000000 are allowed"):
        load(tmp_path, {"a": probe}, experiment="stop = 1e12\nstep = 1e-3")


def test_not_enough_space_is_refused_before_any_fmu_is_instantiated(tmp_path, probe, monkeypatch):
    monkeypatch.setattr(master_mod, "_Slave", None)
    monkeypatch.setattr(run_mod.shutil, "disk_usage", lambda p: type("U", (), {"free": 10_000})())
    with pytest.raises(run_mod.OutputFolderError, match=r"not enough space .* 0.01 MB free"):
        run(probe_scenario(tmp_path, probe), out_dir=tmp_path / "out")


@pytest.mark.parametrize("seed", [4294967297, 2 ** 63 - 1, 2 ** 31, -1])
def test_a_seed_the_fmus_cannot_hold_is_refused(tmp_path, probe, seed):
    with pytest.raises(sc.ScenarioError, match=r"sea.seed must be an integer in \[0, 2147483647\]"):
        load(tmp_path, {"a": probe}, extra=f"[sea]\nseed = {seed}")


def test_the_largest_seed_is_taken_and_reaches_the_fmu(tmp_path, probe):
    s = load(tmp_path, {"a": probe}, params={"a": "{ noise = true }"}, extra="[noise]\nseed = 2147483647")
    assert build_system(s, log=None).instances["a"].parameters["noise_seed"] == 2 ** 31 - 1


def test_an_integer_parameter_beyond_32_bits_is_refused(tmp_path, probe):
    s = load(tmp_path, {"a": probe}, params={"a": "{ noise_seed = 4294967297 }"})
    with pytest.raises(sc.ScenarioError, match=r"parameter noise_seed is an FMI Integer \(32 bits\)"):
        build_system(s, log=None)


def test_study_seeds_must_stay_within_32_bits_for_every_run(tmp_path):
    text = ('[study]\ncases = ["W1"]\nseeds = 3\nwave_seed = 2147483646\n'
            '[study.controllers]\ncpd = "cpd_{case}.toml"\n')
    with pytest.raises(study_mod.StudyError, match=r"last run's seed 2147483648 exceeds 2147483647"):
        study_mod.parse(__import__("tomllib").loads(text), base_dir=tmp_path)
    with pytest.raises(study_mod.StudyError, match=r"study.noise_seed must be an integer in \[0, 2147483647\]"):
        study_mod.parse(__import__("tomllib").loads(text.replace("wave_seed = 2147483646", "noise_seed = 4294967297")),
                        base_dir=tmp_path)


def test_a_non_utf8_scenario_or_study_file_is_a_named_error(tmp_path, probe, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes(scenario_text({"a": probe}).encode() + b'description = "caf\xe9"\n')
    assert cli.main(["run", str(path), "--quiet"]) == 2
    assert "not UTF-8 text" in capsys.readouterr().err
    with pytest.raises(study_mod.StudyError, match="not UTF-8 text"):
        study_mod.load(path)
    # a study's scenario file
    (tmp_path / "cpd_W1.toml").write_bytes(path.read_bytes())
    study = tmp_path / "study.toml"
    study.write_text('[study]\ncases = ["W1"]\n[study.controllers]\ncpd = "cpd_{case}.toml"\n')
    assert cli.main(["run", str(study), "--out", str(tmp_path / "s"), "--quiet"]) == 2
    assert "cpd_W1.toml: not UTF-8 text" in capsys.readouterr().err


def _archive(tmp_path, probe, extra_name):
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(probe) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, src.read(item))
        dst.writestr(zipfile.ZipInfo(extra_name), b"x")
    return bad


@pytest.mark.parametrize("name", ["/etc/evil", "resources\\evil.py", "../evil", "C:/evil"])
def test_a_malformed_fmu_archive_is_a_named_error(tmp_path, probe, name, capsys):
    bad = _archive(tmp_path, probe, name)
    path = write_scenario(tmp_path, scenario_text({"a": str(bad)}))
    assert cli.main(["run", str(path), "--quiet", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "is a malformed FMU archive" in err and repr(name) in err


def test_a_file_that_is_not_an_fmu_archive_is_a_named_error(tmp_path, capsys):
    bad = tmp_path / "junk.fmu"
    bad.write_bytes(b"not a zip")
    path = write_scenario(tmp_path, scenario_text({"a": str(bad)}))
    assert cli.main(["run", str(path), "--quiet"]) == 2
    assert "is not a readable FMU (zip) archive" in capsys.readouterr().err


def test_unconnected_inputs_are_listed_in_the_notes(tmp_path, probe):
    outcome = run(probe_scenario(tmp_path, probe), out_dir=tmp_path / "out", figures=False)
    notes = json.loads((tmp_path / "out" / "summary.json").read_text())["notes"]
    assert "unconnected input: a.u (2 variables) of a (FMU Probe) keeps its start values (0) for the whole run" in notes
    assert "unconnected input: a.force.v of a (FMU Probe) keeps its start value (0) for the whole run" in notes
    assert outcome.ok


def test_a_failure_without_a_message_still_says_what_failed(tmp_path, probe):
    s = load(tmp_path, {"a": probe}, params={"a": '{ fail_at = 0.2, fail_mode = "silent" }'})
    outcome = run(s, out_dir=tmp_path / "out", figures=False)
    assert outcome.result.status == "failed"
    assert outcome.result.message.endswith("step from t = 0.2 s failed: AssertionError (raised without a message)")
    assert "unknown error" not in outcome.result.message


def test_pythonfmus_unknown_error_is_explained():
    text = master_mod._explain("Fatal py exception encountered: [doStep] PyObject_CallMethod\nunknown error")
    assert "could not read the exception" in text


def test_no_extraction_folder_is_left_after_the_process_exits(tmp_path, probe):
    import subprocess
    import sys

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    path = write_scenario(tmp_path, scenario_text({"a": probe}))
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--quiet", "--out",
                           str(tmp_path / "out")], env={**os.environ, "TMPDIR": str(tmp)},
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert list(tmp.iterdir()) == []
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["summary.json", "timeseries.csv"]


def test_a_signal_after_the_last_step_leaves_the_run_complete_but_is_honoured(tmp_path, probe):
    s = probe_scenario(tmp_path, probe, stop=0.5)
    result = Master(build_system(s, log=None)).run([SendSignal(signal.SIGTERM, at=5)])
    assert result.status == "ok" and result.steps == 5 and result.signal == signal.SIGTERM
    assert run_mod.Outcome(result, tmp_path, {}).exit_code == 143


def test_signals_while_the_figures_are_written_are_deferred(monkeypatch):
    with master_mod.deferred_signals() as caught:
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)
    assert caught[0] == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_an_unwritable_study_folder_is_a_named_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    path = tmp_path / "study.toml"
    scenarios = Path(__file__).resolve().parents[2] / "scenarios"
    path.write_text(f'[study]\ncases = ["W1"]\n[study.controllers]\ncpd = "{scenarios}/cpd_{{case}}.toml"\n')
    assert cli.main(["run", str(path), "--out", str(blocker / "study"), "--quiet"]) == 2
    assert f"error: study folder {blocker / 'study'} is not writable" in capsys.readouterr().err
