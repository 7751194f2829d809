"""The master on probe FMUs: the Gauss-Seidel and Jacobi exchanges against the recursions they
must reproduce, failures mid-run, determinism, parameter bindings, observers and the CLI."""
import json
from pathlib import Path

import numpy as np
import pytest

from orchestrator import cli
from orchestrator.master import Master, Observer
from orchestrator.observers import Progress
from orchestrator.run import run
from orchestrator.system import build_system

from .helpers import load, scenario_text, write_scenario

H = 0.1


def csv(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return header, data


def columns(path):
    header, data = csv(path)
    return {name: data[:, i] for i, name in enumerate(header)}


@pytest.fixture
def probe(toy_fmus):
    return str(toy_fmus["Probe"])


def chain(tmp_path, probe, algorithm):
    """a.r = rho t feeds b.u.a; b.y = b.s + g b.u (feedthrough), b.s integrates b.u."""
    s = load(tmp_path, {"a": probe, "b": probe}, [("a.r", "b.u.a")],
             experiment=f'stop = 1.0\nalgorithm = "{algorithm}"',
             params={"a": "{ rate = 2.0 }", "b": "{ gain = 3.0 }"},
             extra='[output]\nrecord = ["a.r", "b.u", "b.s", "b.y"]')
    out = run(s, out_dir=tmp_path / algorithm, figures=False)
    assert out.ok, out.result.message
    return columns(tmp_path / algorithm / "timeseries.csv")


def test_gauss_seidel_passes_feedthrough_values_at_the_same_instant(tmp_path, probe):
    c = chain(tmp_path, probe, "gauss-seidel")
    t = np.arange(11) * H
    assert np.array_equal(c["time"], 0.0 + np.arange(11) * H)   # t_k = t_0 + k h, n + 1 points
    r = 2.0 * t
    s = np.concatenate([[0.0], np.cumsum(H * r)[:-1]])            # s_{k+1} = s_k + h u_k
    np.testing.assert_allclose(c["b.u.a"], r, atol=1e-12)
    np.testing.assert_allclose(c["b.s.a"], s, atol=1e-12)
    np.testing.assert_allclose(c["b.y.a"], s + 3.0 * r, atol=1e-12)
    np.testing.assert_allclose(c["b.u.b"], 0.0)                    # unconnected: start value


def test_jacobi_lags_a_feedthrough_link_by_one_step(tmp_path, probe):
    gs = chain(tmp_path, probe, "gauss-seidel")
    j = chain(tmp_path, probe, "jacobi")
    r = gs["a.r.v"]
    # The states see the same inputs (set before every step); the feedthrough output read at
    # t_k was computed from the input set at t_{k-1} (at t_0 from the connected value r_0 = 0).
    np.testing.assert_allclose(j["b.s.a"], gs["b.s.a"], atol=1e-12)
    np.testing.assert_allclose(j["b.y.a"], gs["b.s.a"] + 3.0 * np.concatenate([[0.0], r[:-1]]), atol=1e-12)


def test_jacobi_starts_from_a_consistent_exchange_at_t0(tmp_path, probe):
    # a.r = 2 t feeds b.u.a, b.y.a = b.s.a + 3 b.u.a feeds c.u.a (two feedthrough hops), from
    # t_0 = 1 s where a.r is not 0: at t_0 every feedthrough output follows the connected
    # values (libcosim's initialisation), from t_1 on each hop lags one step.
    s = load(tmp_path, {"a": probe, "b": probe, "c": probe}, [("a.r", "b.u.a"), ("b.y.a", "c.u.a")],
             experiment='start = 1.0\nstop = 2.0\nalgorithm = "jacobi"',
             params={"a": "{ rate = 2.0 }", "b": "{ gain = 3.0 }", "c": "{ gain = 0.5 }"},
             extra='[output]\nrecord = ["a.r", "b.s", "b.y", "c.s", "c.y"]')
    out = run(s, out_dir=tmp_path / "out", figures=False)
    assert out.ok, out.result.message
    c = columns(tmp_path / "out" / "timeseries.csv")
    r = c["a.r.v"]
    b_u = np.concatenate([[r[0]], r[:-1]])                  # the input b.y.a was computed from
    np.testing.assert_allclose(c["b.y.a"], c["b.s.a"] + 3.0 * b_u, atol=1e-12)
    c_u = np.concatenate([[c["b.y.a"][0]], c["b.y.a"][:-1]])
    np.testing.assert_allclose(c["c.y.a"], c["c.s.a"] + 0.5 * c_u, atol=1e-12)
    assert c["c.y.a"][0] == pytest.approx(0.5 * 3.0 * 2.0)  # r(1 s) = 2 through both hops


def test_mutual_feeding_without_an_algebraic_loop(tmp_path, probe):
    # a.y = a.s + 2 a.u with a.u <- b.s (a state); b.y = b.s + 3 b.u with b.u <- a.y.
    s = load(tmp_path, {"a": probe, "b": probe}, [("b.s", "a.u"), ("a.y", "b.u")],
             params={"a": "{ gain = 2.0, s0 = 1.0 }", "b": "{ gain = 3.0, s0 = 0.5 }"},
             extra='[output]\nrecord = ["a.s", "a.y", "b.s", "b.y"]')
    out = run(s, out_dir=tmp_path / "out", figures=False)
    assert out.ok, out.result.message
    c = columns(tmp_path / "out" / "timeseries.csv")
    a_s, b_s = np.array([1.0, 1.0]), np.array([0.5, 0.5])
    for k in range(11):
        a_y = a_s + 2.0 * b_s
        b_y = b_s + 3.0 * a_y
        for name, val in (("a.s", a_s), ("a.y", a_y), ("b.s", b_s), ("b.y", b_y)):
            np.testing.assert_allclose([c[f"{name}.a"][k], c[f"{name}.b"][k]], val, rtol=1e-13)
        a_s, b_s = a_s + H * b_s, b_s + H * a_y


def failing(tmp_path, probe, mode, at, name="fail"):
    text = scenario_text({"a": probe, "b": probe}, [("a.y", "b.u")], name=name,
                         params={"a": f'{{ fail_at = {at}, fail_mode = "{mode}", rate = 1.0 }}'},
                         extra='[output]\nrecord = ["a.r", "b.s"]')
    return write_scenario(tmp_path, text)


@pytest.mark.parametrize("mode, at, instance, when, text, rows", [
    ("raise", 0.35, "a", 0.4, "probe output failure requested at t = 0.4", 4),
    ("nan", 0.2, "b", 0.2, "input u.a received the non-finite value nan", 2),
    ("step", 0.3, "a", 0.3, "probe step failure requested at t = 0.3", 4),
])
def test_a_failing_fmu_stops_the_run_and_keeps_the_record(tmp_path, probe, mode, at, instance, when, text, rows):
    out = run(failing(tmp_path, probe, mode, at), out_dir=tmp_path / "out", figures=False)
    assert not out.ok
    msg = out.result.message
    assert msg.startswith(f"{instance} (FMU Probe) failed at t = {when:g} s"), msg
    assert text in msg
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["message"] == msg
    assert summary["failed_instance"] == instance and summary["failed_time"] == pytest.approx(when)
    c = columns(tmp_path / "out" / "timeseries.csv")
    # Every communication point before the failure is there, with its values.
    np.testing.assert_allclose(c["time"], np.arange(rows) * H, atol=1e-12)
    np.testing.assert_allclose(c["a.r.v"], np.arange(rows) * H, atol=1e-12)
    assert summary["steps_done"] == round(when / H)


def test_a_failure_at_initialisation_names_the_parameter(tmp_path, probe):
    text = scenario_text({"a": probe}, params={"a": '{ fail_mode = "bogus" }'})
    out = run(write_scenario(tmp_path, text), out_dir=tmp_path / "out", figures=False)
    assert not out.ok
    assert "a (FMU Probe) failed at t = 0 s: it logged an error during initialisation" in out.result.message
    assert "fail_mode must be raise, nan, step, silent, base or hang, got 'bogus'" in out.result.message
    assert out.result.phase == "initialisation" and out.exit_code == 2   # a bad input: rc 2
    lines = (tmp_path / "out" / "timeseries.csv").read_text().splitlines()
    assert len(lines) == 1 and lines[0].startswith("time,")     # the header only
    assert out.summary["steps_done"] == 0


def test_the_cli_exits_non_zero_on_a_failed_run_and_on_a_scenario_error(tmp_path, probe, capsys):
    path = failing(tmp_path, probe, "raise", 0.2)
    assert cli.main(["run", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    err = capsys.readouterr()
    assert "a (FMU Probe) failed at t = 0.2 s" in err.err and f"results in {tmp_path / 'o'}" in err.out
    bad = write_scenario(tmp_path, scenario_text({"a": probe}, experiment="stop = 1.0\nstep = 0"), "bad.toml")
    assert cli.main(["run", str(bad), "--quiet"]) == 2
    assert "experiment.step must be > 0" in capsys.readouterr().err
    good = write_scenario(tmp_path, scenario_text({"a": probe}), "good.toml")
    assert cli.main(["run", str(good), "--out", str(tmp_path / "g"), "--quiet"]) == 0
    assert (tmp_path / "g" / "timeseries.csv").exists()


def noisy(tmp_path, probe, name, params="{ noise = true }", seed=7):
    text = scenario_text({"a": probe}, params={"a": params}, extra=f"[noise]\nseed = {seed}\n", name=name)
    out = run(write_scenario(tmp_path, text, f"{name}.toml"), out_dir=tmp_path / name, figures=False)
    assert out.ok, out.result.message
    return (tmp_path / name / "timeseries.csv").read_bytes()


def test_same_seed_gives_a_byte_identical_csv(tmp_path, probe):
    first, second = noisy(tmp_path, probe, "r1"), noisy(tmp_path, probe, "r2")
    assert first == second
    assert noisy(tmp_path, probe, "r3", seed=8) != first


def test_noise_seed_binding_and_instance_override(tmp_path, probe):
    bound = noisy(tmp_path, probe, "bound", seed=7)
    direct = noisy(tmp_path, probe, "direct", "{ noise = true, noise_seed = 7 }", seed=99)
    assert bound == direct                           # the instance's own value wins over [noise]
    assert noisy(tmp_path, probe, "other", seed=99) != bound


def test_experiment_bindings_reach_the_fmu(tmp_path, probe):
    s = load(tmp_path, {"a": probe, "b": probe}, experiment="stop = 1.0\nstep = 0.05\nwarmup = 0.5",
             params={"b": "{ dt = 0.2 }"}, extra='[output]\nrecord = ["a.echo", "b.echo"]')
    out = run(s, out_dir=tmp_path / "out", figures=False)
    c = columns(tmp_path / "out" / "timeseries.csv")
    assert len(c["time"]) == 21
    np.testing.assert_array_equal(c["a.echo.dt"], 0.05)
    np.testing.assert_array_equal(c["a.echo.mission_start"], 0.5)
    np.testing.assert_array_equal(c["b.echo.dt"], 0.2)
    assert out.summary["fmus"]["a"]["parameters"] == {"mission_start": 0.5, "dt": 0.05}


class Spy(Observer):
    def __init__(self):
        self.calls = []

    def on_start(self, system, layout):
        self.calls.append(("start", system.scenario.name))

    def on_step(self, k, t, values):
        self.calls.append(("step", k, t))

    def on_end(self, result):
        self.calls.append(("end", result.status, result.steps, result.samples))


def test_observers_see_every_communication_point(tmp_path, probe):
    s = load(tmp_path, {"a": probe}, experiment="start = 0.3\nstop = 0.8")
    spy = Spy()
    result = Master(build_system(s, log=None)).run([spy])
    assert spy.calls[0] == ("start", "test") and spy.calls[-1] == ("end", "ok", 5, 6)
    assert [c[1:] for c in spy.calls[1:-1]] == [(k, 0.3 + k * 0.1) for k in range(6)]
    assert set(result.wall["fmus"]) == {"a"}
    assert 0.0 <= result.wall["fmus"]["a"] <= result.wall["loop"] <= result.wall["total"]


def test_summary_contents(tmp_path, probe):
    s = load(tmp_path, {"a": probe}, extra="[sea]\nseed = 4\n[noise]\nseed = 5\n")
    out = run(s, out_dir=tmp_path / "out", figures=False)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["steps_done"] == 10 and summary["samples"] == 11
    assert summary["scenario"]["experiment"] == {"stop": 1.0}
    assert summary["seeds"] == {"sea.seed": 4, "noise.seed": 5}
    assert set(summary["versions"]) >= {"python", "numpy", "scipy", "casadi", "fmpy", "pythonfmu"}
    assert set(summary["wall_time"]["fmus"]) == {"a"} and summary["wall_time"]["master"] >= 0.0
    assert out.summary == summary


def test_progress_bar_reports_the_real_time_factor(tmp_path, probe, capsys):
    s = load(tmp_path, {"a": probe}, experiment="stop = 2.0")
    Master(build_system(s, log=None)).run([Progress(disable=False, every_steps=5)])
    err = capsys.readouterr().err
    assert "x real time" in err and "t = 2.0/2.0 s" in err


class Interrupt(Observer):
    def on_step(self, k, t, values):
        if k == 3:
            raise KeyboardInterrupt


def test_an_interrupted_run_writes_what_it_recorded(tmp_path, probe):
    from orchestrator.observers import Recorder

    s = load(tmp_path, {"a": probe}, params={"a": "{ rate = 1.0 }"}, extra='[output]\nrecord = ["a.r"]')
    recorder = Recorder(tmp_path / "out")
    result = Master(build_system(s, log=None)).run([recorder, Interrupt()])
    assert result.status == "interrupted" and result.signal == 2
    assert result.message == "interrupted by SIGINT at t = 0.3 s"
    c = columns(tmp_path / "out" / "timeseries.csv")
    np.testing.assert_allclose(c["a.r.v"], [0.0, 0.1, 0.2, 0.3], atol=1e-12)
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] == "interrupted"


def test_loaded_fmus_do_not_shadow_the_installed_packages(tmp_path, probe):
    # A pythonfmu FMU puts its resources (with copies of pythonfmu and components) first on
    # sys.path; in a fresh process whose first FMU-related import is the master, the
    # packages must still come from the installation after a run.
    import subprocess
    import sys

    path = write_scenario(tmp_path, scenario_text({"a": probe}))
    code = ("import sys\n"
            "from orchestrator import master, scenario, system\n"
            f"s = system.build_system(scenario.load({str(path)!r}), log=None)\n"
            "assert master.Master(s).run().status == 'ok'\n"
            "import pythonfmu.builder, components.fmi.adapter\n"
            "print(pythonfmu.builder.__file__); print(components.fmi.adapter.__file__)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    import components
    import pythonfmu
    builder_file, adapter_file = out.stdout.split()
    assert builder_file.startswith(str(Path(pythonfmu.__file__).parent))
    assert adapter_file.startswith(str(Path(components.__file__).parent))
