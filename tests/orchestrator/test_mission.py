"""[mission] (orchestrator.mission): one section sets the start pose of the Vehicle, the EKF and
the Reference together; contradictions between them, or with [geometry] buoy_distance, are
refused naming both values; the mission keeps its own duration, so a shorter run is cut, not
squeezed. The reference a run records is held against the square written out by hand."""
import json
from pathlib import Path

import numpy as np
import pytest

from components.fmi import build
from orchestrator import api, keys
from orchestrator import scenario as sc
from orchestrator.system import build_system

from .test_scenario import FULL

CPD_W1 = Path(__file__).resolve().parents[2] / "scenarios" / "cpd_W1.toml"

# The Reference alone: its recorded x_ref is the mission.
REFERENCE_ONLY = """
name = "ref"
[experiment]
stop = {stop}
warmup = 300.0
{mission}
[fmus.reference]
fmu = "Reference"
[output]
record = ["reference.x_ref"]
[metrics]
pose = "reference.x_ref"
"""


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    dest = tmp_path_factory.mktemp("fmus")
    build.ensure_built(("Vehicle", "EKF", "Reference", "WaveField", "CPD"), dest, log=None)
    return dest


def pose_parameters(system):
    names = ("x0.x", "x0.depth", "start_x", "start_depth", "side", "mission_duration")
    return {n: {k: v for k, v in i.parameters.items() if k in names} for n, i in system.instances.items()}


def test_the_defaults_are_the_papers_mission():
    d = keys.SCENARIO
    assert (d["mission.depth"].default, d["mission.start_x"].default, d["mission.side"].default,
            4 * d["mission.leg_duration"].default) == (8.0, 50.0, 5.0, 300.0)   # (50, -8) m, 5 m, 300 s


def test_one_section_sets_the_three_fmus(fmu_dir):
    s = api.load(CPD_W1, {"mission.depth": 12.0, "mission.start_x": 80.0,
                                           "mission.side": 4.0, "mission.leg_duration": 50.0})
    p = pose_parameters(build_system(s, fmu_dir=fmu_dir, log=None))
    assert p["vehicle"] == p["ekf"] == {"x0.x": 80.0, "x0.depth": 12.0}
    assert p["reference"] == {"start_x": 80.0, "start_depth": 12.0, "side": 4.0, "mission_duration": 200.0}
    assert p["waves"] == p["controller"] == {}
    # the older name of start_x moves with it (the file says buoy_distance = 50)
    assert s.data["geometry"]["buoy_distance"] == 80.0 and s.overrides["mission.start_x"] == 80.0


@pytest.mark.parametrize("extra, message", [
    ('[mission]\nstart_x = 45.0\n', r"mission.start_x = 45.0 contradicts geometry.buoy_distance = 40.0"),
    ('[mission]\ndepth = 4.0\n', r"does not fit under the surface: its top side is at depth .* = -1.0 m"),
    ('[mission]\ndepth = 30.0\nside = 2.0\n', r"does not fit above the seabed: mission.depth = 30.0 m, "
                                              r"geometry.water_depth = 30.0 m"),
    ('[mission]\nside = 0.0\n', r"mission.side must be > 0"),
    ('[mission]\ndepht = 10.0\n', r"unknown scenario key 'mission.depht'"),
    ('[mission]\ndepth = "deep"\n', r"mission.depth must be a number"),
])
def test_a_mission_that_cannot_be_flown_is_refused(extra, message):
    with pytest.raises(sc.ScenarioError, match=message):
        sc.loads(FULL + extra)


def test_buoy_distance_alone_or_equal_is_the_start_x():
    assert sc.loads(FULL).mission.start_x == 40.0
    assert sc.loads(FULL + "[mission]\nstart_x = 40.0\n").mission.start_x == 40.0


@pytest.mark.parametrize("setting, message", [
    ({"fmus.vehicle.parameters.x0.depth": 3.0},
     r"start pose \(depth\): fmus.vehicle.parameters.x0.depth = 3.0 contradicts mission.depth \(bound to "
     r"fmus.ekf's x0.depth\) = 8.0"),
    ({"fmus.ekf.parameters.x0.x": 51.0},
     r"start pose \(x\): fmus.ekf.parameters.x0.x = 51.0 contradicts mission.start_x \(bound to fmus.vehicle's "
     r"x0.x\) = 50.0"),
    ({"fmus.reference.parameters.start_depth": 9.0},
     r"start pose \(depth\): fmus.reference.parameters.start_depth = 9.0 contradicts mission.depth"),
    ({"fmus.vehicle.parameters.x0.theta": 0.1},
     r"start pose \(theta\): fmus.vehicle.parameters.x0.theta = 0.1 contradicts fmus.ekf's x0.theta \(its "
     r"default\) = 0.0"),
])
def test_a_start_pose_that_contradicts_another_fmus_is_refused_naming_both(fmu_dir, setting, message):
    with pytest.raises(sc.ScenarioError, match=message):
        build_system(api.load(CPD_W1, setting), fmu_dir=fmu_dir, log=None)


def test_a_start_pose_given_alike_on_every_fmu_is_accepted(fmu_dir):
    s = api.load(CPD_W1, {"fmus.vehicle.parameters.x0.theta": 0.1,
                                           "fmus.ekf.parameters.x0.theta": 0.1,
                                           "fmus.vehicle.parameters.x0.depth": 8.0})
    build_system(s, fmu_dir=fmu_dir, log=None)


def square(t, x0=50.0, d0=8.0, side=5.0, start=300.0, leg=75.0):
    """The paper's square by hand: forward, up, back, down at side / leg m/s, held outside."""
    s = np.clip((np.asarray(t) - start) / leg, 0.0, 4.0)
    x = x0 + side * np.clip(s, 0, 1) - side * np.clip(s - 2, 0, 1)
    d = d0 - side * np.clip(s - 1, 0, 1) + side * np.clip(s - 3, 0, 1)
    return np.column_stack([x, d, np.zeros_like(x)])


def run_reference(tmp_path, fmu_dir, stop, mission=""):
    path = tmp_path / f"ref_{stop}.toml"
    path.write_text(REFERENCE_ONLY.format(stop=stop, mission=mission))
    return api.run(path, tmp_path / f"out_{stop}", fmu_dir=fmu_dir)


def test_a_shorter_run_is_cut_not_squeezed(tmp_path, fmu_dir):
    cut = run_reference(tmp_path, fmu_dir, 330.0)
    full = run_reference(tmp_path, fmu_dir, 600.0)
    ref_cut, ref_full = cut["reference.x_ref"], full["reference.x_ref"]
    np.testing.assert_allclose(ref_full, square(full.time), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ref_cut, ref_full[:len(cut.time)])            # the same square, cut
    assert ref_cut[-1, 0] == pytest.approx(52.0)                                # 30 s at 5 m / 75 s
    assert any(n.startswith("mission: the run ends at t = 330 s, 30 s into the 300 s mission (0.4 of its 4 legs)")
               for n in cut.notes)
    assert not any(n.startswith("mission:") for n in full.notes)
    assert cut.summary["mission"] == {"depth": 8.0, "start_x": 50.0, "side": 5.0, "leg_duration": 75.0,
                                      "start": 300.0, "end": 600.0}


def test_a_shorter_mission_is_its_own_keys(tmp_path, fmu_dir):
    run = run_reference(tmp_path, fmu_dir, 340.0, "[mission]\nside = 2.0\nleg_duration = 10.0")
    np.testing.assert_allclose(run["reference.x_ref"], square(run.time, side=2.0, leg=10.0), rtol=0, atol=1e-9)


@pytest.mark.slow
def test_the_vehicle_and_its_estimate_start_where_the_mission_does(tmp_path, fmu_dir):
    """The C-PD loop at 12 m depth, 80 m from the buoy, mission from t = 0: the recorded true
    pose and the reference both start at (80, 12), and the loop tracks the square from there."""
    r = api.run(CPD_W1, tmp_path, fmu_dir=fmu_dir,
                overrides=["mission.depth=12", "mission.start_x=80", "experiment.warmup=0", "experiment.stop=20"])
    assert r.status == "ok" and r.outcome == "completed"
    np.testing.assert_array_equal(r["vehicle.eta"][0], [80.0, 12.0, 0.0])
    np.testing.assert_array_equal(r["reference.x_ref"][0], [80.0, 12.0, 0.0])
    assert abs(r["ekf.x_hat"][0, :2] - [80.0, 12.0]).max() < 0.5               # one noisy update from there
    assert (r.rmse[:2] < 0.5).all()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["overrides"] == {"mission.depth": 12, "mission.start_x": 80, "experiment.warmup": 0,
                                    "experiment.stop": 20}
