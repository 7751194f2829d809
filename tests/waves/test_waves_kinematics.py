"""WaveComponents: elevation (eq. WaveEquation), particle velocity (eqs. ParticleVelocityX/Z)
and acceleration, checked against physical laws and textbook forms."""
import math

import numpy as np
import pytest

from components.parameters import GRAVITY as g
from components.waves import kinematics
from components.waves.dispersion import wavenumber
from components.waves.kinematics import WaveComponents
from components.waves.spectrum import BUOY_CASES, buoy_spectrum, m0

D = 54.0
README_HM0 = {"W1": 2.85, "W2": 3.25, "W3": 3.31}


def single(a=0.5, omega=0.8, phase=0.3, depth=D, second_order=False):
    return WaveComponents.from_omega([a], [omega], [phase], depth, second_order=second_order)


def few(second_order=True, depth=D):
    return WaveComponents.from_omega([0.4, 0.7, 0.2], [0.5, 0.75, 1.3], [0.1, 2.0, 4.0],
                                     depth, second_order=second_order)


@pytest.mark.parametrize("case", BUOY_CASES)
def test_significant_height_of_synthesised_record(case):
    """4 std(zeta) over 3 h at 0.5 s: within 3 % of 4 sqrt(m0) (bin widths) and of the
    trapezoidal value of the data README."""
    f, S = buoy_spectrum(case)
    waves = WaveComponents.from_spectrum(f, S, D, seed=7)
    t = np.arange(0.0, 3 * 3600.0, 0.5)
    hs = 4 * np.std(waves.elevation(0.0, t))
    assert hs == pytest.approx(4 * math.sqrt(m0(f, S)), rel=0.03)
    assert hs == pytest.approx(README_HM0[case], rel=0.03)


def test_amplitudes_use_each_bins_own_width():
    f, S = buoy_spectrum("W3")
    waves = WaveComponents.from_spectrum(f, S, D, seed=1)
    assert np.sum(waves.amplitude**2 / 2) == pytest.approx(m0(f, S), rel=1e-12)
    np.testing.assert_allclose(waves.frequency, f)
    residual = waves.omega**2 - g * waves.k * np.tanh(waves.k * D)
    assert np.max(np.abs(residual) / waves.omega**2) < 1e-10


def test_phases_seeded_uniform():
    f, S = buoy_spectrum("W1")
    a = WaveComponents.from_spectrum(f, S, D, seed=11, n_components=400)
    b = WaveComponents.from_spectrum(f, S, D, seed=11, n_components=400)
    c = WaveComponents.from_spectrum(f, S, D, seed=12, n_components=400)
    np.testing.assert_array_equal(a.phase, b.phase)
    assert not np.allclose(a.phase, c.phase)
    assert a.phase.min() >= 0 and a.phase.max() < 2 * np.pi
    # roughly uniform: each quarter of [0, 2 pi) holds about a quarter of the phases
    counts = np.histogram(a.phase, bins=4, range=(0, 2 * np.pi))[0]
    assert np.all(np.abs(counts - 100) < 35)


def test_resampling_keeps_the_energy():
    f, S = buoy_spectrum("W2")
    waves = WaveComponents.from_spectrum(f, S, D, seed=0, n_components=2000)
    assert waves.n_components == 2000
    np.testing.assert_allclose(np.diff(waves.frequency), np.diff(waves.frequency)[0])
    assert np.sum(waves.amplitude**2 / 2) == pytest.approx(m0(f, S, "trapezoid"), rel=2e-3)


def test_linear_velocity_is_divergence_free_and_irrotational():
    waves = few(second_order=False)
    x, z, t, h = np.array([3.0, 40.0]), np.array([-2.0, -9.0]), 5.0, 1e-4
    u_xp, w_xp = waves.velocity(x + h, z, t)
    u_xm, w_xm = waves.velocity(x - h, z, t)
    u_zp, w_zp = waves.velocity(x, z + h, t)
    u_zm, w_zm = waves.velocity(x, z - h, t)
    div = (u_xp - u_xm + w_zp - w_zm) / (2 * h)
    curl = (u_zp - u_zm - (w_xp - w_xm)) / (2 * h)
    scale = np.abs((u_xp - u_xm) / (2 * h)).max()
    assert np.abs(div).max() < 1e-7 * max(scale, 1) and scale > 1e-3
    assert np.abs(curl).max() < 1e-7 * max(scale, 1)


def test_second_order_velocity_is_also_potential_flow():
    waves = WaveComponents.from_omega([1.0], [0.45], [0.2], 12.0, second_order=True)
    x, z, t, h = np.array([1.0, 7.0]), np.array([-1.0, -6.0]), 2.0, 1e-4
    du_dx = (waves.velocity(x + h, z, t)[0] - waves.velocity(x - h, z, t)[0]) / (2 * h)
    dw_dz = (waves.velocity(x, z + h, t)[1] - waves.velocity(x, z - h, t)[1]) / (2 * h)
    assert np.abs(du_dx + dw_dz).max() < 1e-7


def test_velocity_decays_as_cosh_ratio():
    a, omega = 0.6, 0.7
    waves = single(a=a, omega=omega, phase=0.0)
    k = wavenumber(omega, D)
    z = np.linspace(-D, 0.0, 12)
    # at t = 0, x = 0: theta = 0, u is at its crest; at x = lambda/4, w is
    u0 = waves.velocity(0.0, z, 0.0)[0]
    w0 = waves.velocity(np.pi / (2 * k), z, 0.0)[1]
    np.testing.assert_allclose(u0 / u0[-1], np.cosh(k * (z + D)) / np.cosh(k * D), rtol=1e-12)
    np.testing.assert_allclose(w0 / w0[-1], np.sinh(k * (z + D)) / np.sinh(k * D),
                               rtol=1e-10, atol=1e-15)
    # textbook amplitude a omega cosh k(z+d) / sinh kd (finite-depth k)
    np.testing.assert_allclose(u0, a * omega * np.cosh(k * (z + D)) / np.sinh(k * D),
                               rtol=1e-12)


def test_surface_kinematic_condition_linear():
    """w_p(x, 0, t) = d zeta / dt for the linear sea (finite differences of elevation)."""
    waves = few(second_order=False)
    x, t, h = np.array([0.0, 25.0, 50.0]), 13.0, 1e-4
    dzeta_dt = (waves.elevation(x, t + h) - waves.elevation(x, t - h)) / (2 * h)
    np.testing.assert_allclose(waves.velocity(x, 0.0, t)[1], dzeta_dt, rtol=1e-7, atol=1e-10)


def test_deep_water_limit_of_profiles():
    k = np.array([0.05, 0.2])
    omega = np.sqrt(g * k)
    deep = WaveComponents([0.3, 0.5], omega, k, [0.4, 1.1], math.inf)
    finite = WaveComponents([0.3, 0.5], omega, k, [0.4, 1.1], 2000.0)
    x, z, t = np.array([0.0, 10.0]), np.array([-1.0, -20.0]), 3.0
    for a, b in zip(deep.kinematics(x, z, t), finite.kinematics(x, z, t)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    one = WaveComponents([0.3], omega[:1], k[:1], [0.0], math.inf, second_order=True)
    zz = np.linspace(-60.0, 0.0, 7)
    u = one.velocity(0.0, zz, 0.0)[0]
    np.testing.assert_allclose(u / u[-1], np.exp(k[0] * zz), rtol=1e-12)  # e^{kz} profile
    np.testing.assert_allclose(u[-1], 0.3 * omega[0], rtol=1e-12)          # a omega at z = 0
    assert one.velocity(0.0, -1.0, 0.0)[0].shape == ()


def test_acceleration_is_time_derivative_of_velocity():
    for waves in (few(second_order=True), few(second_order=False), few(depth=math.inf)):
        x, z, t, h = np.array([0.0, 30.0, 51.0]), np.array([-3.0, -5.0, -8.0]), 21.0, 1e-4
        up, wp = waves.velocity(x, z, t + h)
        um, wm = waves.velocity(x, z, t - h)
        du, dw = waves.acceleration(x, z, t)
        np.testing.assert_allclose(du, (up - um) / (2 * h), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(dw, (wp - wm) / (2 * h), rtol=1e-6, atol=1e-9)


def test_second_order_terms_vanish_with_steepness():
    """2nd/1st order amplitude ratio ~ k a: proportional to a, zero as a -> 0. The velocity
    term is compared to Stokes' (3/4) a^2 omega k cosh 2k(z+d) / sinh^4 kd."""
    omega, d, z = 0.9, 15.0, -2.0
    k = wavenumber(omega, d)
    t = np.linspace(0.0, 2 * np.pi / omega, 400, endpoint=False)
    ratios_zeta, ratios_u = [], []
    for a in (0.5, 0.05, 0.005):
        lin = WaveComponents.from_omega([a], [omega], [0.0], d, second_order=False)
        non = WaveComponents.from_omega([a], [omega], [0.0], d, second_order=True)
        zeta2 = non.elevation(0.0, t) - lin.elevation(0.0, t)
        u2 = non.velocity(0.0, z, t)[0] - lin.velocity(0.0, z, t)[0]
        stokes_u2 = 0.75 * a**2 * omega * k * np.cosh(2 * k * (z + d)) / np.sinh(k * d) ** 4
        np.testing.assert_allclose(u2, stokes_u2 * np.cos(-2 * omega * t), rtol=1e-9,
                                   atol=1e-12 * stokes_u2)
        np.testing.assert_allclose(np.abs(zeta2).max(), 0.5 * k * a**2, rtol=1e-9)
        ratios_zeta.append(np.abs(zeta2).max() / np.abs(lin.elevation(0.0, t)).max() / (k * a))
        ratios_u.append(np.abs(u2).max() / np.abs(lin.velocity(0.0, z, t)[0]).max() / (k * a))
    np.testing.assert_allclose(ratios_zeta, 0.5, rtol=1e-6)        # ratio / (k a) constant
    np.testing.assert_allclose(ratios_u, ratios_u[0], rtol=1e-6)


def test_broadcasting_matches_pointwise():
    waves = few()
    x = np.array([0.0, 10.0, 50.0])[:, None]
    t = np.array([0.0, 1.5, 7.0, 300.0])[None, :]
    z = -4.0
    zeta = waves.elevation(x, t)
    u, w = waves.velocity(x, z, t)
    assert zeta.shape == u.shape == w.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            assert zeta[i, j] == pytest.approx(float(waves.elevation(x[i, 0], t[0, j])), abs=1e-14)
            ui, wi = waves.velocity(x[i, 0], z, t[0, j])
            assert (u[i, j], w[i, j]) == pytest.approx((float(ui), float(wi)), abs=1e-14)


@pytest.mark.parametrize("depth, second_order", [(D, True), (D, False), (math.inf, True), (8.0, True)])
def test_held_points_kernel_is_the_direct_kernel_on_every_pair(depth, second_order):
    """The angle-addition kernel for fixed points over many times (the predictor's
    horizon) against the direct kernel on the flattened (time, point) pairs."""
    f, S = buoy_spectrum("W3")
    waves = WaveComponents.from_spectrum(f, S, depth, seed=4, second_order=second_order)
    x = 50.0 + np.linspace(-0.23, 0.23, 9)
    z = -np.linspace(0.5, 7.5, 9)
    t = 300.0 + 0.1 * np.arange(51)
    held = waves._kinematics_held(x, z, t)
    direct = waves._kinematics(np.tile(x, t.size), np.tile(z, t.size), np.repeat(t, x.size))
    for h, d in zip(held, direct):
        assert h.shape == (t.size, x.size)
        np.testing.assert_allclose(h, d.reshape(t.size, x.size), rtol=1e-10, atol=1e-12 * np.abs(d).max())


def test_chunked_evaluation_equals_unchunked(monkeypatch):
    f, S = buoy_spectrum("W1")
    waves = WaveComponents.from_spectrum(f, S, D, seed=3)
    t = np.arange(0.0, 200.0, 0.5)
    ref = waves.elevation(50.0, t), waves.kinematics(50.0, -5.0, t)
    monkeypatch.setattr(kinematics, "_CHUNK_ELEMENTS", 100)
    np.testing.assert_allclose(waves.elevation(50.0, t), ref[0], rtol=1e-13, atol=1e-15)
    for a, b in zip(waves.kinematics(50.0, -5.0, t), ref[1]):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15)


def test_arrays_are_read_only_copies():
    amp = np.array([0.5, 0.2])
    waves = WaveComponents.from_omega(amp, [0.5, 0.9], [0.0, 1.0], D)
    amp[0] = 99.0
    assert waves.amplitude[0] == 0.5
    with pytest.raises(ValueError):
        waves.amplitude[0] = 1.0


@pytest.mark.parametrize("kwargs, name", [
    (dict(depth=0.0), "depth"), (dict(depth=-5.0), "depth"), (dict(depth=np.nan), "depth"),
    (dict(amplitude=[-0.1, 0.2]), "amplitude"), (dict(omega=[0.5, 0.0]), "omega"),
    (dict(k=[0.1]), "k"), (dict(phase=[0.0, np.inf]), "phase"),
    (dict(second_order="yes"), "second_order"),
])
def test_bad_components_raise_naming_it(kwargs, name):
    base = dict(amplitude=[0.1, 0.2], omega=[0.5, 0.9], k=[0.03, 0.08], phase=[0.0, 1.0],
                depth=D)
    base.update(kwargs)
    with pytest.raises(ValueError, match=name):
        WaveComponents(**base)


def test_bad_evaluation_points_raise():
    waves = few()
    with pytest.raises(ValueError, match="z must be >= -depth"):
        waves.velocity(0.0, -D - 1.0, 0.0)
    with pytest.raises(ValueError, match="x must be finite"):
        waves.elevation(np.nan, 0.0)
    with pytest.raises(ValueError, match="t must be finite"):
        waves.velocity(0.0, -1.0, np.inf)


def test_bad_from_spectrum_arguments():
    f, S = buoy_spectrum("W1")
    with pytest.raises(ValueError, match="seed"):
        WaveComponents.from_spectrum(f, S, D, seed=-1)
    with pytest.raises(ValueError, match="n_components"):
        WaveComponents.from_spectrum(f, S, D, seed=0, n_components=1)
    with pytest.raises(ValueError, match="f_range"):
        WaveComponents.from_spectrum(f, S, D, seed=0, f_range=(0.3, 0.1))
    with pytest.raises(ValueError, match="S must"):
        WaveComponents.from_spectrum(f, -S, D, seed=0)
    with pytest.raises(ValueError, match="depth"):
        WaveComponents.from_spectrum(f, S, 0.0, seed=0)
    with pytest.raises(ValueError, match="dispersion_relation"):
        WaveComponents.from_spectrum(f, S, D, seed=0, dispersion_relation="shallow")
