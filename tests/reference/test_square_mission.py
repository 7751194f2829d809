"""The square mission (paper, Section "Scenario Configuration"): corners, holds, spacing,
horizon, pitch, bad input."""
import json

import numpy as np
import pytest

from components.reference import Reference, SquareMission

# The paper's mission in this project's frame (depth positive down): start (50, 8) m, 5 m side.
CORNERS = np.array([[50.0, 8.0], [55.0, 8.0], [55.0, 3.0], [50.0, 3.0], [50.0, 8.0]])


def grid(k, h=0.1):
    """Communication time t_k from the integer k (docs/architecture.md, "Time")."""
    return 0.0 + k * h


def test_reaches_each_corner_at_its_time():
    m = SquareMission()
    for i, corner in enumerate(CORNERS):
        t = 300.0 + i * 300.0 / 4
        np.testing.assert_allclose(m.reference(t)[:2], corner, atol=1e-12)
        # Same when the time comes from the integer step grid (t_k = k h carries rounding).
        np.testing.assert_allclose(m.reference(grid(3000 + i * 750))[:2], corner, atol=1e-12)
    # One step before a corner the vehicle is still short of it, on the incoming leg.
    for i in range(1, 5):
        before = m.reference(grid(3000 + i * 750 - 1))[:2]
        assert np.linalg.norm(before - CORNERS[i]) == pytest.approx(5.0 / 750, rel=1e-9)


def test_mid_leg_is_the_midpoint():
    m = SquareMission()
    for i in range(4):
        t = 300.0 + (i + 0.5) * 75.0
        np.testing.assert_allclose(m.reference(t)[:2], 0.5 * (CORNERS[i] + CORNERS[i + 1]),
                                   atol=1e-12)


def test_holds_start_before_and_end_after_the_mission():
    m = SquareMission()
    before = m.reference(np.array([grid(k) for k in range(0, 3001, 7)] + [299.96]))
    np.testing.assert_array_equal(before, np.tile([50.0, 8.0, 0.0], (len(before), 1)))
    after = m.reference(np.array([grid(k) for k in range(6000, 7000, 13)] + [1e6]))
    np.testing.assert_array_equal(after, np.tile([50.0, 8.0, 0.0], (len(after), 1)))


def test_points_uniformly_spaced_along_each_leg():
    m = SquareMission()
    ref = m.reference(np.array([grid(k) for k in range(3000, 6001)]))
    step = np.diff(ref[:, :2], axis=0)
    for i in range(4):
        leg = step[i * 750:(i + 1) * 750]
        direction = (CORNERS[i + 1] - CORNERS[i]) / 5.0
        np.testing.assert_allclose(leg, np.tile(direction * 5.0 / 750, (750, 1)), atol=1e-12)


def test_pitch_reference_is_zero():
    m = SquareMission()
    t = np.linspace(-10.0, 700.0, 7111)
    assert np.all(m.reference(t)[:, 2] == 0.0)
    assert np.all(m.horizon(451.23)[:, 2] == 0.0)


@pytest.mark.parametrize("N", [1, 20, 50])
def test_horizon_rows_are_the_references_one_step_apart(N):
    m = SquareMission(horizon=N)
    for t in [0.0, 299.0, 299.95, grid(2995), 300.0, 337.55, grid(3749), 450.0, 599.3, 600.0,
              650.0]:
        h = m.horizon(t)
        assert h.shape == (N + 1, 3)
        expected = np.array([m.reference(t + j * 0.1) for j in range(N + 1)])
        np.testing.assert_array_equal(h, expected)


def test_other_geometry_and_timing():
    # A 2 m square over 40 s starting at t = 10 s, sampled at 0.5 s (20 steps per leg).
    m = SquareMission(start_x=-3.0, start_depth=4.0, side=2.0, mission_start=10.0,
                      mission_duration=40.0, dt=0.5, horizon=3)
    np.testing.assert_allclose(m.corner_times(), [10.0, 20.0, 30.0, 40.0, 50.0])
    expected = [[-3.0, 4.0], [-1.0, 4.0], [-1.0, 2.0], [-3.0, 2.0], [-3.0, 4.0]]
    for t, c in zip(m.corner_times(), expected):
        np.testing.assert_allclose(m.reference(t)[:2], c, atol=1e-12)
    # The reference holds over a step (zero-order hold): 10.0 <= t < 10.5 gives the start.
    np.testing.assert_array_equal(m.reference(10.49), m.reference(10.0))
    np.testing.assert_allclose(m.reference(10.5)[:2], [-3.0 + 2.0 / 20, 4.0])


def test_component_ports_and_no_hidden_state():
    r = Reference(horizon=20)
    out = r.output(401.3, {})
    assert set(out) == {"x_ref", "x_ref_horizon"}
    assert out["x_ref"].shape == (3,) and out["x_ref_horizon"].shape == (63,)
    h = r.mission.horizon(401.3)
    # Row-major flattening: [x0, d0, th0, x1, d1, th1, ...].
    np.testing.assert_array_equal(out["x_ref_horizon"][0:3], h[0])
    np.testing.assert_array_equal(out["x_ref_horizon"][3:6], h[1])
    np.testing.assert_array_equal(out["x_ref_horizon"][-3:], h[-1])
    np.testing.assert_array_equal(out["x_ref"], r.mission.reference(401.3))
    # A pure function of t: advancing changes nothing, the state is empty and JSON-able.
    r.advance(401.3, 0.1, {})
    np.testing.assert_array_equal(r.output(401.3, {})["x_ref_horizon"], out["x_ref_horizon"])
    assert json.loads(json.dumps(r.get_state())) == {}
    r.set_state({})
    with pytest.raises(ValueError):
        r.set_state({"k": 3})


def test_component_output_does_not_alias_the_mission():
    r = Reference()
    out = r.output(350.0, {})
    out["x_ref"][:] = -1.0
    out["x_ref_horizon"][:] = -1.0
    assert r.output(350.0, {})["x_ref"][0] > 0.0


@pytest.mark.parametrize("kwargs, name", [
    ({"start_depth": 0.0}, "start_depth"),
    ({"start_depth": -8.0}, "start_depth"),
    ({"start_depth": 4.0}, "start_depth - side"),
    ({"side": 0.0}, "side"),
    ({"side": float("nan")}, "side"),
    ({"start_x": float("inf")}, "start_x"),
    ({"dt": 0.0}, "dt"),
    ({"dt": -0.1}, "dt"),
    ({"mission_start": -1.0}, "mission_start"),
    ({"mission_duration": 0.0}, "mission_duration"),
    ({"mission_duration": 300.05}, "mission_duration"),
    ({"horizon": 0}, "horizon"),
    ({"horizon": 2.5}, "horizon"),
])
def test_bad_parameters_raise_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name.replace("-", r"\-")):
        SquareMission(**kwargs)


def test_bad_time_raises():
    m = SquareMission()
    with pytest.raises(ValueError, match="t must be finite"):
        m.reference(float("nan"))
    with pytest.raises(ValueError, match="t must be finite"):
        Reference().output(float("inf"), {})
