"""The C-PD loop of the paper co-simulated from the project's FMUs (short: 5 s warm-up, 20 s
mission): results folder, equality with the in-process loop, and the Jacobi lag."""
import json
import math

import numpy as np
import pytest

from orchestrator import scenario as sc
from orchestrator.inprocess import declared_parameters, run_inprocess, slave_class
from orchestrator.run import run

pytestmark = pytest.mark.slow   # co-simulations of the C-PD loop

CPD = """
name = "cpd_short"
description = "C-PD, sea state W1, short mission"
[experiment]
start = 0.0
stop = 25.0
step = 0.1
warmup = 5.0
algorithm = "gauss-seidel"
[sea]
state = "W1"
seed = 1
[noise]
seed = 2
[geometry]
buoy_distance = 50.0
water_depth = 54.0
[mission]
leg_duration = 5.0      # the whole square in the 20 s after the warm-up
[fmus.waves]
fmu = "WaveField"
[fmus.vehicle]
fmu = "Vehicle"
[fmus.ekf]
fmu = "EKF"
[fmus.reference]
fmu = "Reference"
[fmus.controller]
fmu = "CPD"
# The previous gains: the Jacobi comparison below runs the loop without lag compensation,
# which the designed gains need under Jacobi (components/control/cpd.py).
parameters = { gains = "previous" }
[[connections]]
from = "vehicle.eta"
to = "waves.eta"
[[connections]]
from = "vehicle.nu"
to = "waves.nu"
[[connections]]
from = "waves.tau_E"
to = "vehicle.tau_E"
[[connections]]
from = "vehicle.y"
to = "ekf.y"
[[connections]]
from = "controller.mu"
to = "ekf.mu"
[[connections]]
from = "ekf.x_hat"
to = "controller.x_hat"
[[connections]]
from = "reference.x_ref"
to = "controller.x_ref"
[[connections]]
from = "controller.mu"
to = "vehicle.mu"
[output]
record = ["vehicle.eta", "vehicle.nu", "vehicle.y", "ekf.x_hat", "reference.x_ref", "controller.mu",
          "waves.tau_E", "waves.zeta_buoy", "ekf.mu"]
"""


@pytest.fixture(scope="module")
def fmu_dir(project_fmu_dir):
    return project_fmu_dir


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenario") / "cpd_short.toml"
    path.write_text(CPD)
    return sc.load(path)


def columns(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {n: data[:, i] for i, n in enumerate(header)}


@pytest.fixture(scope="module")
def gauss_seidel(scenario, fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("gs")
    return run(scenario, out_dir=out, fmu_dir=fmu_dir)


@pytest.fixture(scope="module")
def jacobi(scenario, fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("jacobi")
    return run(scenario, out_dir=out, fmu_dir=fmu_dir, algorithm="jacobi", figures=False)


def test_the_run_writes_csv_summary_and_figures(gauss_seidel):
    out = gauss_seidel
    assert out.ok, out.result.message
    assert out.result.order == ["vehicle", "waves", "ekf", "reference", "controller"]  # the paper's loop
    for name in ("timeseries.csv", "summary.json", "trajectory.png", "errors.png"):
        assert (out.out_dir / name).stat().st_size > 0
    assert (out.out_dir / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out.out_dir / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["steps_done"] == 250 and summary["samples"] == 251
    assert set(summary["wall_time"]["fmus"]) == {"waves", "vehicle", "ekf", "reference", "controller"}
    m = summary["metrics"]
    assert m["window"] == [5.0, 25.0] and m["samples"] == 201
    for dof in ("surge", "heave", "pitch"):
        # tracking, not diverging: errors below the 5 m side of the square (pitch below 45 deg)
        limit = math.radians(45.0) if dof == "pitch" else 5.0
        assert 0.0 < m[dof]["rmse"] <= m[dof]["max_error"] < limit
    assert m["power"]["mean_W"] > 0.0
    assert m["power"]["energy_J"] == pytest.approx(m["power"]["mean_W"] * 20.0)
    # the scenario's bindings reached the FMUs
    params = summary["fmus"]
    assert params["reference"]["parameters"]["mission_start"] == 5.0
    assert params["reference"]["parameters"]["mission_duration"] == 20.0
    assert params["vehicle"]["parameters"]["x0.x"] == 50.0 and params["vehicle"]["parameters"]["noise_seed"] == 2
    # (the physics options always: no [physics] is the paper preset, applied to every load model)
    assert params["waves"]["parameters"] == {"sea_state": "W1", "wave_seed": 1, "water_depth": 54.0,
                                             "munk": "absolute", "drag": "absolute", "wave_inertia": "paper",
                                             "strip_velocity": "centre", "fluid_acceleration": "earth",
                                             "froude_krylov_moment": "none"}


def test_gauss_seidel_reproduces_the_inprocess_loop(scenario, gauss_seidel):
    co = columns(gauss_seidel.out_dir / "timeseries.csv")
    ref = run_inprocess(scenario)
    assert sorted(ref.names) == sorted(n for n in co if n != "time")
    np.testing.assert_array_equal(co["time"], ref.times)
    for name in ref.names:
        np.testing.assert_allclose(co[name], ref.column(name), rtol=0, atol=1e-9, err_msg=name)
    # the EKF predicts with the control of the same step (no artificial delay)
    np.testing.assert_array_equal(co["ekf.mu.surge"], co["controller.mu.surge"])


def test_same_seed_gives_a_byte_identical_csv(scenario, fmu_dir, gauss_seidel, tmp_path):
    again = run(scenario, out_dir=tmp_path, fmu_dir=fmu_dir, figures=False)
    assert (tmp_path / "timeseries.csv").read_bytes() == (gauss_seidel.out_dir / "timeseries.csv").read_bytes()


def wave_model(scenario):
    cls = slave_class("WaveField")
    return cls.make_model(sc.resolve_parameters(scenario, "waves", declared_parameters(cls), "WaveField"))


def load_at(waves, c, k, j, t):
    """tau_E of the sea at time t for the pose recorded at row j."""
    eta = np.array([c[f"vehicle.eta.{d}"][j] for d in ("x", "depth", "theta")])
    nu = np.array([c[f"vehicle.nu.{d}"][j] for d in ("u", "w", "q")])
    return waves.output(t, {"eta": eta, "nu": nu})["tau_E"]


def test_jacobi_lags_the_feedthrough_by_one_step(scenario, gauss_seidel, jacobi):
    assert jacobi.ok, jacobi.result.message
    gs = columns(gauss_seidel.out_dir / "timeseries.csv")
    ja = columns(jacobi.out_dir / "timeseries.csv")
    waves = wave_model(scenario)
    for k in (1, 50, 137, 250):
        t = gs["time"][k]
        tau_gs = [gs[f"waves.tau_E.{c}"][k] for c in "XZM"]
        tau_ja = [ja[f"waves.tau_E.{c}"][k] for c in "XZM"]
        # Gauss-Seidel: the load at t_k on the pose at t_k; Jacobi: on the pose at t_{k-1}.
        np.testing.assert_allclose(tau_gs, load_at(waves, gs, k, k, t), rtol=0, atol=1e-9)
        np.testing.assert_allclose(tau_ja, load_at(waves, ja, k, k - 1, t), rtol=0, atol=1e-9)
    # Only a lag (two extra steps around the feedback loop, y -> x_hat -> mu): Jacobi still
    # tracks the same mission, somewhat worse, most in the fast pitch loop.
    for d in ("x", "depth"):
        assert 0.0 < np.max(np.abs(ja[f"vehicle.eta.{d}"] - gs[f"vehicle.eta.{d}"])) < 1.0
    mg, mj = gauss_seidel.summary["metrics"], jacobi.summary["metrics"]
    for dof, factor in (("surge", 1.5), ("heave", 1.5), ("pitch", 2.5)):
        assert mg[dof]["rmse"] / factor < mj[dof]["rmse"] < mg[dof]["rmse"] * factor
