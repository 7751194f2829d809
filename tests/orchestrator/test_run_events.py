"""A vehicle that tumbles or breaches the surface is an outcome of the run, recorded with its
time (summary.json ``outcome``/``events``), with status "ok" and the loss-of-control flag
set: the tumbling run goes on to its stop time, the breaching one stops at the breach."""
import json
import re

import numpy as np
import pytest

from orchestrator import scenario as sc
from orchestrator.outcome import events, loss_of_control
from orchestrator.run import run

# No controller: mu reads as zero. The vehicle is positively buoyant (B - W = 2 N), so from
# 0.3 m it rises through the surface within seconds; spun at q = 60 rad/s at 8 m (the reference's start) it turns
# past 90 deg against the pitch damping (I q' = -(M_q + M_qq |q|) q: the angle grows as a
# logarithm of t, past 1.6 rad within 0.2 s).
TEMPLATE = """
[experiment]
stop = {stop}
warmup = 0.0
[sea]
state = "W1"
seed = 1
[mission]
depth = {depth}         # the vehicle starts here, at the mission's start
side = 0.2
[fmus.waves]
fmu = "WaveField"
[fmus.vehicle]
fmu = "Vehicle"
parameters = {{ "x0.q" = {q} }}
[fmus.reference]
fmu = "Reference"
[[connections]]
from = "vehicle.eta"
to = "waves.eta"
[[connections]]
from = "vehicle.nu"
to = "waves.nu"
[[connections]]
from = "waves.tau_E"
to = "vehicle.tau_E"
[metrics]
control = "vehicle.eta"
"""


@pytest.fixture(scope="module")
def fmu_dir(project_fmu_dir):
    return project_fmu_dir


def go(tmp_path, fmu_dir, **values):
    path = tmp_path / "s.toml"
    path.write_text(TEMPLATE.format(**values))
    out = run(sc.load(path), out_dir=tmp_path / "out", fmu_dir=fmu_dir, figures=False, log=None)
    return out, json.loads((out.out_dir / "summary.json").read_text())


def recorded(out_dir):
    with open(out_dir / "timeseries.csv") as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(out_dir / "timeseries.csv", delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, i] for i, n in enumerate(header)}


def test_a_tumble_is_recorded_and_the_run_goes_on(tmp_path, fmu_dir):
    out, summary = go(tmp_path, fmu_dir, stop=4.0, depth=8.0, q=60.0)
    assert summary["status"] == "ok" and out.ok
    assert summary["steps_done"] == 40 and summary["ended"] is None
    assert summary["outcome"] == "tumble"
    data = recorded(out.out_dir)
    first = data["time"][np.argmax(np.abs(data["vehicle.eta.theta"]) > np.pi / 2)]
    assert summary["events"] == [{"kind": "tumble", "time": pytest.approx(first)}]
    lost = summary["metrics"]["loss_of_control"]
    assert summary["control_lost"] and lost["lost_control"] and "pitch" in lost["reason"]


def test_a_breach_stops_the_run_as_an_outcome(tmp_path, fmu_dir):
    out, summary = go(tmp_path, fmu_dir, stop=60.0, depth=0.3, q=0.0)
    assert summary["status"] == "ok" and out.ok
    assert summary["outcome"] == "breach"
    data = recorded(out.out_dir)
    depth = data["vehicle.eta.depth"]
    # The last recorded point is the first above the surface, and the run stopped there.
    assert depth[-1] < 0.0 and (depth[:-1] >= 0.0).all()
    t_breach = data["time"][-1]
    assert 0.0 < t_breach < 60.0
    assert summary["ended"]["kind"] == "breach" and summary["ended"]["time"] == pytest.approx(t_breach)
    assert {"kind": "breach", "time": pytest.approx(t_breach)} in summary["events"]
    assert summary["steps_done"] == round(t_breach / 0.1)
    assert summary["metrics"]["window_covered"][1] == pytest.approx(t_breach)
    # (the breach itself is a loss of control)
    assert summary["control_lost"] and summary["metrics"]["loss_of_control"]["lost_control"]


def test_events_and_loss_of_control_on_a_pose_series():
    t = np.arange(5) * 0.1
    pose = np.zeros((5, 3))
    pose[:, 1] = [3.0, 2.0, 1.0, -0.1, -0.2]
    pose[:, 2] = [0.0, 1.0, 1.6, 1.0, 0.0]
    assert events(t, pose) == [{"kind": "tumble", "time": 0.2}, {"kind": "breach", "time": pytest.approx(0.3)}]
    assert events(t, np.zeros((5, 3)) + [0.0, 1.0, 0.0]) == []
    verdict = loss_of_control(t[:2], pose[:2], pose[:2])
    assert not verdict["lost_control"]
    verdict = loss_of_control(t[3:], pose[3:], pose[3:])
    assert verdict["lost_control"] and verdict["reason"] == "breach" and verdict["time"] == pytest.approx(0.3)


# The console: what happened, when, and where the results are, as the run's last lines.
def cli_run(tmp_path, fmu_dir, capsys, *options, template=TEMPLATE, **values):
    from orchestrator import cli

    path = tmp_path / "s.toml"
    path.write_text(template.format(**values))
    code = cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--fmu-dir", str(fmu_dir), "--quiet",
                     *options])
    return code, capsys.readouterr().out.strip().splitlines()


@pytest.mark.slow
def test_a_breach_says_so_in_the_last_lines_and_fails_a_script_that_asks(tmp_path, fmu_dir, capsys):
    code, lines = cli_run(tmp_path, fmu_dir, capsys, stop=60.0, depth=0.3, q=0.0)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    t = summary["ended"]["time"]
    assert code == 0
    assert lines[-2].startswith(f"BREACH at t = {t:.10g} s: the vehicle rose above the still-water surface")
    assert lines[-2].endswith(f"the run stopped there, {summary['steps_done']} of 600 steps")
    assert lines[-1] == f"results in {tmp_path / 'out'} (summary.json: outcome, events, metrics.loss_of_control)"
    assert lines[0].startswith(f"s: {summary['steps_done']} steps in ")
    code, lines = cli_run(tmp_path, fmu_dir, capsys, "--fail-on-loss", stop=60.0, depth=0.3, q=0.0)
    assert code == 3 and lines[-2].startswith("BREACH at t = ")


@pytest.mark.slow
def test_a_tumble_says_so_and_the_run_goes_on(tmp_path, fmu_dir, capsys):
    code, lines = cli_run(tmp_path, fmu_dir, capsys, "--fail-on-loss", stop=4.0, depth=8.0, q=60.0)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert code == 3
    assert lines[-2] == (f"TUMBLE at t = {summary['events'][0]['time']:.10g} s: |pitch| exceeded 90 deg; "
                         f"the run went on to t = 4 s")


def test_a_run_without_loss_passes_fail_on_loss(tmp_path, fmu_dir, capsys):
    code, lines = cli_run(tmp_path, fmu_dir, capsys, "--fail-on-loss", stop=1.2, depth=8.0, q=0.0)
    assert code == 0
    assert lines[0].startswith("s: 12 steps in ") and lines[-1] == f"results in {tmp_path / 'out'}"
    assert not any(line.startswith(("BREACH", "TUMBLE")) for line in lines)


def test_a_run_that_ends_at_its_first_point_does_not_claim_steps(tmp_path, fmu_dir, capsys):
    """The vehicle starts above the surface (no mission to contradict it): the run ends at t_0,
    and the console says so instead of "0 steps ... 0x real time"."""
    no_reference = (TEMPLATE.replace('[fmus.reference]\nfmu = "Reference"\n', "")
                    .replace("[mission]\ndepth = {depth}", "[mission]")
                    .replace('parameters = {{ "x0.q" = {q} }}', 'parameters = {{ "x0.depth" = {depth}, "x0.q" = {q} }}'))
    code, lines = cli_run(tmp_path, fmu_dir, capsys, template=no_reference, stop=1.2, depth=-0.5, q=0.0)
    assert code == 0
    assert lines[0] == "s: stopped at t = 0 s, before the first step (breach): nothing was simulated"
    assert not any(re.search(r"\b0 steps", line) for line in lines)
    assert lines[-2].startswith("BREACH at t = 0 s") and lines[-2].endswith("the run stopped there, before its first step")
    assert lines[-1].startswith("results in ")
