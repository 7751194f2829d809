"""The physics options of the wave load (components.waves.physics): the laws and limit cases
of each relative/full term against independent expressions (Fossen's C_A from the vehicle's
Coriolis matrix, the analytic Airy acceleration), the paper preset equal to the printed
form bit for bit, and one physics in the true and the predicted load."""
import math

import numpy as np
import pytest

from components import frames
from components.dswp.predictor import DSWP
from components.parameters import TABLE_II
from components.vehicle import dynamics
from components.waves import loads
from components.waves.field import WaveField
from components.waves.kinematics import WaveComponents
from components.waves.physics import PRESETS, Physics, resolve

FIELD = WaveField(sea_state="W3", wave_seed=4, n_components=64)
WAVES = FIELD.waves
POSES = [(50.0, 3.0, 0.1, 12.3), (47.0, 1.0, -0.3, 99.9), (52.0, 8.0, 0.0, 301.0)]
ALL = [Physics(m, d, i) for m in ("absolute", "relative") for d in ("absolute", "relative")
       for i in ("paper", "full")] + [PRESETS["full"]]


def added_mass_coriolis(nu):
    """C_A(nu) nu, independently: the vehicle's C(nu) nu minus that with no added mass."""
    no_added = TABLE_II.with_(X_udot=0.0, Z_wdot=0.0, X_qdot=0.0)
    nu = np.asarray(nu, float)
    return dynamics.coriolis(nu, TABLE_II) @ nu - dynamics.coriolis(nu, no_added) @ nu


def particle_velocity_body(x, depth, theta, t):
    u, w = WAVES.velocity(x, frames.depth_to_z(depth), t)
    return np.array(frames.wave_velocity_to_body(float(u), float(w), theta))


@pytest.mark.parametrize("pose", POSES)
def test_a_vehicle_moving_with_the_water_feels_no_relative_drag_and_no_munk_moment(pose):
    x, depth, theta, t = pose
    u_p, w_p = particle_velocity_body(x, depth, theta, t)
    nu = np.array([u_p, w_p, 0.0])
    relative = loads.wave_loads(WAVES, x, depth, theta, t, nu=nu,
                                physics=Physics(munk="relative", drag="relative"))
    # The inertia alone: the paper's form with the drag coefficients switched off.
    no_drag = TABLE_II.with_(X_u=0.0, X_uu=0.0, Z_w=0.0, Z_ww=0.0)
    inertia = loads.wave_loads(WAVES, x, depth, theta, t, params=no_drag)
    own_drag = dynamics.damping(nu, TABLE_II) @ nu
    # The vehicle model subtracts C_A(nu) nu and D(nu) nu; what remains in surge and heave at
    # the centre is the inertia of the wave load alone.
    remaining = relative - added_mass_coriolis(nu) - own_drag
    np.testing.assert_allclose(remaining[:2], inertia[:2], rtol=0, atol=1e-10)
    # The Munk moment C_A(nu_r) nu_r is zero: the load cancels the vehicle's C_A(nu) nu.
    munk = loads.munk_load(nu[None, :], np.array([u_p]), np.array([w_p]), TABLE_II)[0]
    np.testing.assert_allclose(munk, added_mass_coriolis(nu), rtol=0, atol=1e-12)


def test_the_relative_munk_load_at_rest_in_a_current_is_the_munk_moment_of_the_current():
    nu_p = np.array([0.4, -0.2])
    munk = loads.munk_load(np.zeros((1, 3)), nu_p[:1], nu_p[1:], TABLE_II)[0]
    # nu = 0: C_A(0) 0 - C_A(-nu_p) (-nu_p); pitch row (A_11 - A_33) u_p w_p with a minus.
    expected = -added_mass_coriolis([-nu_p[0], -nu_p[1], 0.0])
    np.testing.assert_allclose(munk, expected, rtol=0, atol=1e-15)
    assert munk[2] == pytest.approx(-(TABLE_II.X_udot - TABLE_II.Z_wdot) * 0.4 * -0.2)


def test_froude_krylov_and_m_a_nudot_p_against_the_analytic_airy_acceleration():
    a, omega, eps, d = 0.8, 2 * math.pi / 8.0, 0.3, 54.0
    one = WaveComponents.from_omega([a], [omega], [eps], d, second_order=False)
    k = float(one.k[0])
    x, depth, t = 10.0, 4.0, 17.0
    paper = loads.wave_loads(one, x, depth, 0.0, t, n_strips=1)
    full = loads.wave_loads(one, x, depth, 0.0, t, n_strips=1, physics=Physics(wave_inertia="full"))
    z = -depth
    phase = k * x - omega * t + eps
    du_dt = a * omega ** 2 * math.cosh(k * (z + d)) / math.sinh(k * d) * math.sin(phase)
    dw_dt = -a * omega ** 2 * math.sinh(k * (z + d)) / math.sinh(k * d) * math.cos(phase)
    rho_V = TABLE_II.B / TABLE_II.g          # displaced mass, 11.7 kg
    assert rho_V == pytest.approx(11.70, abs=0.005)
    # theta = 0: body x is earth x, body z is down (-w); one strip lies at the centre.
    np.testing.assert_allclose(full - paper, [rho_V * du_dt, -rho_V * dw_dt, TABLE_II.M_udot * du_dt],
                               rtol=1e-9, atol=1e-12)


def test_the_paper_preset_is_the_printed_form_bit_for_bit():
    nu = np.array([0.3, -0.1, 0.05])
    t = np.linspace(300.0, 302.0, 21)
    default = loads.wave_loads(WAVES, 50.0, 3.0, 0.1, t)
    assert np.array_equal(loads.wave_loads(WAVES, 50.0, 3.0, 0.1, t, physics="paper"), default)
    assert np.array_equal(loads.wave_loads(WAVES, 50.0, 3.0, 0.1, t, physics=PRESETS["paper"], nu=nu),
                          default)
    old = loads.wave_loads(WAVES, 50.0, 3.0, 0.1, t, relative_velocity=True, nu=nu)
    assert np.array_equal(loads.wave_loads(WAVES, 50.0, 3.0, 0.1, t, nu=nu, physics=Physics(drag="relative")),
                          old)


def test_presets_and_overrides():
    assert resolve("consistent") == Physics("relative", "relative", "full")
    assert resolve("consistent", munk="absolute") == Physics("absolute", "relative", "full")
    with pytest.raises(ValueError, match="munk"):
        Physics(munk="sideways")
    with pytest.raises(ValueError, match="preset"):
        resolve("nice")
    with pytest.raises(ValueError, match="nu"):
        loads.wave_loads(WAVES, 50.0, 3.0, 0.0, 1.0, physics="consistent")


@pytest.mark.parametrize("physics", ALL, ids=lambda p: "-".join(p.as_dict().values()))
def test_the_true_and_the_predicted_load_are_one_model(physics):
    """The WaveField and the DSWP evaluate the one load function with their physics: the
    field's tau_E is wave_loads of its sea, the predictor's row 0 wave_loads of its estimate;
    FF and NMPC take that row as their load."""
    field = WaveField(sea_state="W1", wave_seed=2, n_components=64, **physics.as_dict())
    dswp = DSWP(record_length=20.0, N=5, **physics.as_dict())
    x_hat = np.array([50.0, 4.0, 0.05, 0.2, -0.1, 0.02])
    t = 0.0
    for k in range(int(20.0 / 0.1) + 1):
        t = 0.1 * k
        zeta = field.output(t, {"eta": x_hat[:3], "nu": x_hat[3:]})["zeta_buoy"]
        out = dswp.output(t, {"zeta_buoy": zeta, "x_hat": x_hat})
        if k < 200:
            dswp.advance(t, 0.1, {"zeta_buoy": zeta, "x_hat": x_hat})
    true = field.output(t, {"eta": x_hat[:3], "nu": x_hat[3:]})["tau_E"]
    np.testing.assert_array_equal(true, loads.wave_loads(field.waves, *x_hat[:3], t, nu=x_hat[3:],
                                                         physics=physics))
    est = dswp.estimate(t, {"zeta_buoy": zeta, "x_hat": x_hat})
    assert est is not None and est.waves is not None
    predicted, jac = loads.wave_loads(est.waves, *x_hat[:3], t + 0.1 * np.arange(6), nu=x_hat[3:],
                                      physics=physics, jacobian=True)
    np.testing.assert_allclose(out["tau_pred"][:18].reshape(6, 3), predicted, rtol=1e-12, atol=1e-12)
    # and its d tau_pred / d nu, which the NMPC's model uses (zero for the paper's forms)
    np.testing.assert_allclose(out["dtau_dnu"][:54].reshape(6, 3, 3), jac, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("physics", ALL, ids=lambda p: "-".join(p.as_dict().values()))
def test_the_nmpc_model_equals_the_plant_for_each_option(physics):
    """The NMPC's CasADi step and the Vehicle's compiled step over the same state, thrust and
    load of the option give the same next state."""
    from components.control.nmpc_ocp import OcpConfig, shooting_step
    from components.vehicle.model import Vehicle
    x = np.array([50.0, 4.0, 0.05, 0.2, -0.1, 0.02])
    tau_E = loads.wave_loads(WAVES, *x[:3], 300.0, nu=x[3:], physics=physics)
    mu = np.array([0.2, -0.3, 0.1])
    config = OcpConfig()
    F = shooting_step(config)
    model = np.array(F(x, mu, tau_E)).ravel()
    vehicle = Vehicle(x0=x, n_substeps=config.n_substeps)
    vehicle.advance(0.0, config.dt, {"mu": mu, "tau_E": tau_E})
    np.testing.assert_allclose(model, vehicle.state, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("physics", ALL, ids=lambda p: "-".join(p.as_dict().values()))
def test_in_calm_water_every_option_gives_no_load(physics):
    calm = WaveComponents.from_omega([0.0], [0.8], [0.0], 54.0)
    tau = loads.wave_loads(calm, 50.0, 3.0, 0.4, 10.0, nu=[0.5, -0.3, 0.2], physics=physics)
    assert np.array_equal(tau, np.zeros(3))


@pytest.mark.parametrize("physics", ALL, ids=lambda p: "-".join(p.as_dict().values()))
@pytest.mark.parametrize("pose", POSES)
def test_the_velocity_jacobian_of_the_load_equals_its_finite_differences(physics, pose):
    # d tau_E / d nu, which the NMPC's model uses over its horizon, against central differences
    # of the load itself (the Munk part is affine in nu, so the differences are exact there).
    x, depth, theta, t = pose
    nu = np.array([0.3, -0.15, 0.05])
    tau, jac = loads.wave_loads(WAVES, x, depth, theta, t, nu=nu, physics=physics, jacobian=True)
    np.testing.assert_array_equal(tau, loads.wave_loads(WAVES, x, depth, theta, t, nu=nu, physics=physics))
    h = 1e-6
    fd = np.empty((3, 3))
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        fd[:, j] = (loads.wave_loads(WAVES, x, depth, theta, t, nu=nu + step, physics=physics)
                    - loads.wave_loads(WAVES, x, depth, theta, t, nu=nu - step, physics=physics)) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6)
    if not physics.needs_velocity:
        assert not jac.any()


def test_the_jacobian_over_a_horizon_is_the_jacobian_of_each_row():
    physics = PRESETS["consistent"]
    t = 100.0 + 0.1 * np.arange(6)
    nu = np.array([0.2, 0.1, -0.02])
    tau, jac = loads.wave_loads(WAVES, 50.0, 4.0, 0.05, t, nu=nu, physics=physics, jacobian=True)
    assert tau.shape == (6, 3) and jac.shape == (6, 3, 3)
    for k in (0, 5):
        row = loads.wave_loads(WAVES, 50.0, 4.0, 0.05, t[k], nu=nu, physics=physics, jacobian=True)
        np.testing.assert_allclose(jac[k], row[1], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("physics", ALL, ids=lambda p: "-".join(p.as_dict().values()))
@pytest.mark.parametrize("n", [1, 21])
def test_the_predictors_horizon_entry_is_wave_loads_bit_for_bit(physics, n):
    times = 200.0 + 0.1 * np.arange(n)
    nu = np.array([0.2, -0.1, 0.03]) if physics.needs_velocity else None
    want = loads.wave_loads(WAVES, 49.0, 3.5, -0.05, times, nu=nu, physics=physics, jacobian=True)
    got = loads.horizon_loads(WAVES, 49.0, 3.5, -0.05, times, TABLE_II, loads.DEFAULT_N_STRIPS,
                              physics, nu=nu, jacobian=True)
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(
        loads.horizon_loads(WAVES, 49.0, 3.5, -0.05, times, TABLE_II, loads.DEFAULT_N_STRIPS, physics, nu=nu),
        want[0])
