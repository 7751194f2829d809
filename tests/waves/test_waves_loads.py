"""Wave loads tau_E (eq. wave_forces): sign of M_E, strip integration, relative velocity."""
import math

import numpy as np
import pytest
from scipy import integrate

from components.parameters import TABLE_II
from components.waves.kinematics import WaveComponents
from components.waves.loads import strip_offsets, wave_loads
from components.waves.spectrum import buoy_spectrum

D = 54.0
DRAG_ONLY = TABLE_II.with_(X_udot=0.0, Z_wdot=0.0)
INERTIA_ONLY = TABLE_II.with_(X_u=0.0, X_uu=0.0, Z_w=0.0, Z_ww=0.0)


def w1(seed=0):
    f, S = buoy_spectrum("W1")
    return WaveComponents.from_spectrum(f, S, D, seed=seed)


def short_wave(phase):
    """One linear component of wavelength 4 m: w_p varies clearly along a 0.457 m hull."""
    k = 2 * np.pi / 4.0
    omega = math.sqrt(9.81 * k * math.tanh(k * D))
    return WaveComponents([0.3], [omega], [k], [phase], D, second_order=False)


def long_wave():
    """One linear component of wavelength ~63 km: uniform over the hull."""
    k = 1e-4
    omega = math.sqrt(9.81 * k * math.tanh(k * D))
    return WaveComponents([0.5], [omega], [k], [0.7], D, second_order=False)


def test_bow_down_load_gives_nose_down_moment():
    """At t = 0 the phase pi makes w_p = -A sin(k x'): downward flow over the bow
    (x' > 0), upward over the stern. In body axes (z down) that is a positive Z load on
    the bow, which must pitch the nose down: M_E < 0 (Fossen: M = -x' Z)."""
    waves = short_wave(phase=np.pi)
    x, depth = 0.0, 3.0
    bow_w = waves.velocity(x + TABLE_II.length / 2, -depth, 0.0)[1]
    stern_w = waves.velocity(x - TABLE_II.length / 2, -depth, 0.0)[1]
    assert bow_w < 0 < stern_w
    tau = wave_loads(waves, x, depth, 0.0, 0.0, params=DRAG_ONLY)
    assert tau[2] < 0
    # flipping the flow flips the moment
    assert wave_loads(short_wave(phase=0.0), x, depth, 0.0, 0.0, params=DRAG_ONLY)[2] > 0


def test_moment_converges_to_the_integral():
    """M_E = -(1/L) int x' Z_E(x') dx', the integral done by scipy quad on the heave load
    evaluated independently (theta = 0: body z is -wave z)."""
    waves = short_wave(phase=2.0)
    x, depth, t, L = 10.0, 3.0, 1.3, TABLE_II.length
    p = TABLE_II

    def Z(xs):
        nu_z = -waves.velocity(x + xs, -depth, t)[1]
        nudot_z = -waves.acceleration(x + xs, -depth, t)[1]
        return p.Z_wdot * nudot_z + (p.Z_w + p.Z_ww * abs(nu_z)) * nu_z

    exact = -integrate.quad(lambda xs: xs * Z(xs), -L / 2, L / 2, epsabs=1e-13)[0] / L
    assert abs(exact) > 1e-3
    m8 = wave_loads(waves, x, depth, 0.0, t)[2]
    m64 = wave_loads(waves, x, depth, 0.0, t, n_strips=64)[2]
    assert m8 == pytest.approx(exact, rel=3e-2)   # kL = 0.72 rad: a very short wave
    assert m64 == pytest.approx(exact, rel=1e-3)


def test_surge_and_heave_loads_from_rotated_kinematics():
    """X_E, Z_E at the centre from nu_p = R_y(theta)^T [u_p, w_p], built here from the
    body axes: x_b = (cos, sin) and z_b = (sin, -cos) in the wave frame (x, z up)."""
    waves = w1()
    x, depth, theta, t = 50.0, 5.0, 0.3, 123.4
    c, s = math.cos(theta), math.sin(theta)
    u, w = waves.velocity(x, -depth, t)
    du, dw = waves.acceleration(x, -depth, t)
    nu_x, nu_z = u * c + w * s, u * s - w * c
    nudot_x, nudot_z = du * c + dw * s, du * s - dw * c
    p = TABLE_II
    tau = wave_loads(waves, x, depth, theta, t)
    assert tau[0] == pytest.approx(p.X_udot * nudot_x + (p.X_u + p.X_uu * abs(nu_x)) * nu_x,
                                   rel=1e-12)
    assert tau[1] == pytest.approx(p.Z_wdot * nudot_z + (p.Z_w + p.Z_ww * abs(nu_z)) * nu_z,
                                   rel=1e-12)
    tau_i = wave_loads(waves, x, depth, theta, t, params=INERTIA_ONLY)
    assert tau_i[:2] == pytest.approx([p.X_udot * nudot_x, p.Z_wdot * nudot_z], rel=1e-12)


def test_uniform_flow_gives_no_moment():
    """A long wave is uniform over a level hull: M_E -> 0 like k L (the first moment of
    the heave load, Z varies by ~k L along the hull)."""
    L = TABLE_II.length
    ratios = []
    for k in (1e-3, 1e-4, 1e-5):
        omega = math.sqrt(9.81 * k * math.tanh(k * D))
        waves = WaveComponents([0.5], [omega], [k], [0.7], D, second_order=False)
        t = np.linspace(0.0, 2 * np.pi / omega, 7)
        tau = wave_loads(waves, 0.0, 4.0, 0.0, t)
        z_max = np.abs(tau[:, 1]).max()
        assert z_max > 0
        assert np.abs(tau[:, 2]).max() < k * L * L * z_max
        ratios.append(np.abs(tau[:, 2]).max() / z_max)
    assert ratios[1] < ratios[0] / 5 and ratios[2] < ratios[1] / 5


def test_symmetric_heave_load_gives_no_moment():
    """At the crest of w_p (theta_i = pi/2 at the centre) the heave drag is even in x', so a
    symmetric hull feels no drag moment, for any wavelength."""
    waves = short_wave(phase=np.pi / 2)       # theta = k x' + pi/2 at x = 0, t = 0
    tau = wave_loads(waves, 0.0, 3.0, 0.0, 0.0, params=DRAG_ONLY)
    assert abs(tau[1]) > 0.1
    assert abs(tau[2]) < 1e-12 * abs(tau[1])


def test_moment_vanishes_as_hull_shrinks():
    waves = w1()
    ratio_l = 10.0
    m_big = wave_loads(waves, 50.0, 5.0, 0.0, 77.0)[2]
    m_small = wave_loads(waves, 50.0, 5.0, 0.0, 77.0,
                         params=TABLE_II.with_(length=TABLE_II.length / ratio_l))[2]
    assert abs(m_big) > 1e-4
    # a symmetric hull in a smooth field: M_E ~ L^2 dZ/dx' (first moment of a linear load)
    assert m_small / m_big == pytest.approx(ratio_l**-2, rel=0.02)


def test_relative_velocity_vehicle_moving_with_fluid_has_no_relative_drag():
    """nu = nu_p: the drag part of tau_E is D(nu) nu, so with the vehicle's own damping
    -D(nu) nu the net drag (on the relative velocity) is zero."""
    waves = long_wave()
    x, depth, theta, t = 0.0, 6.0, 0.1, 321.0
    u, w = waves.velocity(x, -depth, t)
    c, s = math.cos(theta), math.sin(theta)
    nu = np.array([u * c + w * s, u * s - w * c, 0.0])       # body velocity = fluid's
    p = DRAG_ONLY
    tau = wave_loads(waves, x, depth, theta, t, params=p, relative_velocity=True, nu=nu)
    own_damping = -np.array([(p.X_u + p.X_uu * abs(nu[0])) * nu[0],
                             (p.Z_w + p.Z_ww * abs(nu[1])) * nu[1]])
    assert np.abs(own_damping).max() > 1.0
    np.testing.assert_allclose(own_damping + tau[:2], 0.0, atol=1e-9)
    assert abs(tau[2]) < 1e-6


def test_relative_velocity_equals_absolute_for_vehicle_at_rest():
    waves = w1()
    a = wave_loads(waves, 50.0, 8.0, -0.05, 42.0)
    b = wave_loads(waves, 50.0, 8.0, -0.05, 42.0, relative_velocity=True, nu=np.zeros(3))
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_no_waves_no_load_in_either_form():
    calm = WaveComponents([0.0, 0.0], [0.5, 0.8], [0.03, 0.07], [0.0, 1.0], D)
    nu = np.array([0.4, -0.2, 0.3])
    for rel in (False, True):
        tau = wave_loads(calm, 3.0, 5.0, 0.2, 1.0, relative_velocity=rel, nu=nu)
        np.testing.assert_array_equal(tau, 0.0)


def test_horizon_arrays_match_scalar_calls():
    waves = w1()
    t = 300.0 + 0.1 * np.arange(21)
    x = 50.0 + 0.02 * np.arange(21)
    depth = np.full(21, 8.0)
    theta = np.linspace(-0.1, 0.1, 21)
    nu = np.column_stack([np.linspace(0, 0.3, 21), np.zeros(21), np.zeros(21)])
    tau = wave_loads(waves, x, depth, theta, t)
    tau_rel = wave_loads(waves, x, depth, theta, t, relative_velocity=True, nu=nu)
    assert tau.shape == tau_rel.shape == (21, 3)
    for i in range(21):
        np.testing.assert_allclose(tau[i], wave_loads(waves, x[i], depth[i], theta[i], t[i]),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            tau_rel[i], wave_loads(waves, x[i], depth[i], theta[i], t[i],
                                   relative_velocity=True, nu=nu[i]), rtol=1e-12, atol=1e-12)
    # a fixed (estimated) pose over a horizon of times: the separable kernel, row by row
    # against the direct one, absolute and relative drag, pitched, in 1 m of water
    for pose in ((50.0, 8.0, 0.0), (47.3, 1.0, 0.35)):
        fixed = wave_loads(waves, *pose, t)
        fixed_rel = wave_loads(waves, *pose, t, relative_velocity=True, nu=[0.2, -0.1, 0.05])
        assert fixed.shape == fixed_rel.shape == (21, 3)
        for i in range(21):
            np.testing.assert_allclose(fixed[i], wave_loads(waves, *pose, t[i]), rtol=1e-11, atol=1e-11)
            np.testing.assert_allclose(fixed_rel[i], wave_loads(waves, *pose, t[i], relative_velocity=True,
                                                                nu=[0.2, -0.1, 0.05]), rtol=1e-11, atol=1e-11)


def test_strip_offsets_are_symmetric_midpoints():
    s = strip_offsets(0.457, 8)
    np.testing.assert_allclose(s, -s[::-1], atol=1e-16)
    np.testing.assert_allclose(np.diff(s), 0.457 / 8)
    assert s[0] == pytest.approx(-0.457 / 2 + 0.457 / 16)


@pytest.mark.parametrize("kwargs, match", [
    (dict(depth=-0.5), "above the still-water surface|depth must be >= 0"),
    (dict(depth=60.0), "seabed"),
    (dict(x=np.nan), "x must be finite"),
    (dict(theta=np.inf), "theta must be finite"),
    (dict(t=np.nan), "t must be finite"),
    (dict(depth=[5.0, 6.0], t=[0.0, 1.0, 2.0]), "one length"),
    (dict(relative_velocity=True), "nu"),
    (dict(relative_velocity=True, nu=[0.0, 0.0]), "nu must have shape"),
    (dict(relative_velocity=True, nu=[0.0, np.nan, 0.0]), "nu must be finite"),
    (dict(n_strips=0), "n_strips"),
])
def test_bad_input_raises_naming_it(kwargs, match):
    args = dict(x=0.0, depth=5.0, theta=0.0, t=0.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        wave_loads(w1(), **args)


def test_hull_below_seabed_raises():
    with pytest.raises(ValueError, match="seabed"):
        wave_loads(w1(), 0.0, D - 0.05, -1.2, 0.0)   # nose down: the bow is below the seabed
