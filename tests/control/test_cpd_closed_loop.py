"""C-PD in closed loop with the real vehicle model (components.vehicle), still water:
station keeping (perfect state, raw noisy measurements) and the square mission, checked
against the force balance of Table II."""
import numpy as np
import pytest

from components.control import CascadedPD
from components.parameters import TABLE_II
from components.reference import Reference
from components.vehicle.model import Vehicle
from components.vehicle.sensors import SIGMA_DEFAULT

DT = 0.1
START = np.array([50.0, 8.0, 0.0])


def run(seconds, sigma=np.zeros(6), x0=(50.0, 8.0, 0.0, 0.0, 0.0, 0.0), seed=1, **cpd):
    """Gauss-Seidel loop Reference -> C-PD -> Vehicle; the controller reads the vehicle's
    measurement y directly (no estimator). Returns the true state and reference at t_k."""
    vehicle = Vehicle(x0=x0, sigma=sigma, noise_seed=seed)
    controller = CascadedPD(**cpd)
    reference = Reference()
    states, refs = [], []
    for k in range(int(round(seconds / DT))):
        t = k * DT
        x_ref = reference.output(t, {})["x_ref"]
        inputs = {"x_hat": vehicle.output(t, {})["y"], "x_ref": x_ref}
        mu = controller.output(t, inputs)["mu"]
        controller.advance(t, DT, inputs)
        reference.advance(t, DT, {})
        states.append(vehicle.state)
        refs.append(x_ref)
        vehicle.advance(t, DT, {"mu": mu, "tau_E": np.zeros(3)})
    return np.array(states), np.array(refs), controller


def buoyancy_offset(controller):
    """Steady depth error of a PD against the net buoyancy: K_v K_p Z_max e = W - B."""
    Z_max = 4.0 * TABLE_II.T_max
    return (TABLE_II.W - TABLE_II.B) / (controller.Kv[1] * controller.Kp[1] * Z_max)


def test_holds_station_with_perfect_state():
    states, refs, c = run(60.0)
    err = states[:, :3] - refs
    assert np.max(np.abs(err[:, [0, 2]])) < 1e-6
    # The only offset is the net buoyancy's (a PD has no integral action): 1 cm up.
    assert err[-1, 1] == pytest.approx(buoyancy_offset(c), rel=1e-3)
    assert abs(err[-1, 1]) < 0.02


def test_returns_to_station_from_an_offset():
    states, refs, c = run(40.0, x0=(50.5, 8.4, 0.1, 0.2, -0.1, 0.0))
    err = states[:, :3] - refs
    late = err[200:]
    assert np.max(np.abs(late[:, 0])) < 1e-3 and np.max(np.abs(late[:, 2])) < 1e-3
    assert np.max(np.abs(late[:, 1] - buoyancy_offset(c))) < 1e-3


@pytest.mark.parametrize("seed", [1, 2])
def test_holds_station_with_raw_sensor_noise(seed):
    # USBL-grade 0.10 m position noise fed straight into the derivative: a few centimetres
    # (the designed gains' stiffer surge loop passes a little more of it than the previous).
    states, refs, _ = run(60.0, sigma=SIGMA_DEFAULT, seed=seed)
    err = (states[:, :3] - refs)[100:]
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    assert rms[0] < 0.05 and rms[1] < 0.02 and rms[2] < 0.05
    assert np.max(np.abs(err[:, 0])) < 0.15
    assert np.max(np.abs(err[:, 1])) < 0.03
    assert np.max(np.abs(err[:, 2])) < 0.15


def steady_leg_error(speed, damping_lin, damping_quad, thrust_max, Kp, Kv, bias=0.0):
    """Error e that holds a constant speed v on a leg: thrust K_v tau_max (K_p e - v) balances
    the drag (d_1 + d_2 |v|) v plus a constant load ``bias`` (net buoyancy in heave)."""
    drag = damping_lin * speed + damping_quad * speed * abs(speed) + bias
    return (speed + drag / (Kv * thrust_max)) / Kp


def test_follows_the_square_with_the_force_balance_error():
    states, refs, c = run(600.0)
    err = refs - states[:, :3]                   # e = x_r - x, as in eq. PIDcontrol
    mission = Reference().mission
    v = mission.side / (mission.mission_duration / 4)
    p = TABLE_II
    X_max, Z_max = 4 * p.T_max * np.cos(np.radians(p.alpha_deg)), 4 * p.T_max
    surge = lambda s: steady_leg_error(s, p.X_u, p.X_uu, X_max, c.Kp[0], c.Kv[0])
    # Heave (depth positive down): g_heave = -(W - B) = B - W must also be pushed by thrust.
    heave = lambda s: steady_leg_error(s, p.Z_w, p.Z_ww, Z_max, c.Kp[1], c.Kv[1], p.B - p.W)
    expected = {1: (surge(v), None), 2: (None, heave(-v)), 3: (surge(-v), None),
                4: (None, heave(v))}
    for leg, (e_x, e_d) in expected.items():
        mid = int(round((mission.corner_times()[leg - 1] + 37.5) / DT))
        if e_x is not None:
            assert err[mid, 0] == pytest.approx(e_x, rel=0.03)
        if e_d is not None:
            assert err[mid, 1] == pytest.approx(e_d, rel=0.03)
    # Bounded everywhere, and each corner is visited.
    assert np.max(np.abs(err[:, 0])) < 0.06
    assert np.max(np.abs(err[:, 1])) < 0.10
    assert np.max(np.abs(err[:, 2])) < 0.01
    for corner in mission.corners:
        assert np.min(np.linalg.norm(states[:, :2] - corner, axis=1)) < 0.05


def test_follows_the_square_with_raw_sensor_noise():
    states, refs, _ = run(600.0, sigma=SIGMA_DEFAULT, seed=4)
    err = (refs - states[:, :3])[3000:]
    assert np.max(np.abs(err[:, 0])) < 0.20
    assert np.max(np.abs(err[:, 1])) < 0.12
    assert np.max(np.abs(err[:, 2])) < 0.15
