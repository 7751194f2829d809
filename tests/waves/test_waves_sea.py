"""The sea options of the WaveField: Hs scaled to Table I (4 sqrt(m0) of the realised sea
and the variance of its record), and frequency spacings that keep the spectrum's energy and
do not repeat within a run (the autocorrelation at the uniform grid's period 1 / df)."""
import numpy as np
import pytest

from components.waves import spectrum
from components.waves.field import JONSWAP_F_RANGE, WaveField

TABLE_I_HS = {"W1": 2.78, "W2": 3.47, "W3": 3.24}   # the paper's Table I, as printed


def realised_hs(field):
    return 4.0 * np.sqrt(0.5 * np.sum(field.waves.amplitude ** 2))


@pytest.mark.parametrize("case", ["W1", "W2", "W3"])
def test_scaled_sea_has_the_hs_of_table_i(case):
    plain = WaveField(sea_state=case, wave_seed=3, second_order=False)
    scaled = WaveField(sea_state=case, wave_seed=3, second_order=False, scale_to_Hs=True)
    f, S = spectrum.buoy_spectrum(case)
    # Unscaled: the measured spectrum's own Hs (W2: 3.26 m, 6 % below Table I).
    assert realised_hs(plain) == pytest.approx(spectrum.significant_height(f, S), rel=1e-12)
    assert realised_hs(scaled) == pytest.approx(TABLE_I_HS[case], rel=1e-12)
    # The record's variance is m0 = (Hs / 4)^2: a 3-hour record, first order.
    t = np.arange(0.0, 3 * 3600.0, 0.5)
    zeta = scaled.waves.elevation(0.0, t)
    assert 4.0 * np.std(zeta) == pytest.approx(TABLE_I_HS[case], rel=0.03)
    # The shape is kept: every amplitude scaled by one ratio, phases and frequencies equal.
    ratio = scaled.waves.amplitude / plain.waves.amplitude
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)
    assert np.array_equal(scaled.waves.phase, plain.waves.phase)


def test_scaled_jonswap_has_its_hs_exactly():
    field = WaveField(sea_state="JONSWAP", Hs=2.0, Tp=8.0, scale_to_Hs=True)
    assert realised_hs(field) == pytest.approx(2.0, rel=1e-12)


@pytest.mark.parametrize("spacing", ["geometric", "random"])
def test_spacing_keeps_the_spectrums_energy(spacing):
    Hs, Tp, n = 2.78, 7.1, 100
    field = WaveField(sea_state="JONSWAP", Hs=Hs, Tp=Tp, frequency_spacing=spacing, wave_seed=5)
    f = field.waves.frequency
    assert f.size == n and np.all(np.diff(f) > 0)
    lo, hi = JONSWAP_F_RANGE[0] / Tp, JONSWAP_F_RANGE[1] / Tp
    assert lo <= f[0] and f[-1] <= hi
    # The energy of the band [0.5, 4] f_p by quadrature against the discrete sea's.
    from scipy import integrate
    band = integrate.quad(lambda x: float(spectrum.jonswap(np.array([x]), Hs, Tp)[0]), lo, hi,
                          points=[1.0 / Tp], limit=200)[0]
    assert 0.5 * np.sum(field.waves.amplitude ** 2) == pytest.approx(band, rel=0.02)
    uniform = WaveField(sea_state="JONSWAP", Hs=Hs, Tp=Tp, wave_seed=5)
    assert 0.5 * np.sum(uniform.waves.amplitude ** 2) == pytest.approx(band, rel=0.02)


def autocorrelation(zeta, lag):
    """|correlation| of the analytic signal at ``lag``: 1 when the record's wave groups
    repeat, whatever common phase the carrier has moved by (a uniform grid f_0 + i df moves
    every component by 2 pi f_0 / df in 1 / df)."""
    from scipy.signal import hilbert
    z = hilbert(zeta - zeta.mean())
    a, b = z[:-lag], z[lag:]
    return float(abs(np.vdot(a, b)) / np.sqrt(np.vdot(a, a).real * np.vdot(b, b).real))


def test_geometric_and_random_seas_do_not_repeat_at_the_uniform_period():
    Tp, n, dt = 7.1, 100, 0.1
    period = 1.0 / ((JONSWAP_F_RANGE[1] - JONSWAP_F_RANGE[0]) / Tp / (n - 1))   # 1 / df = 201 s
    lag = int(round(period / dt))
    t = np.arange(0.0, 1200.0, dt)
    seas = {s: WaveField(sea_state="JONSWAP", Hs=2.78, Tp=Tp, frequency_spacing=s, wave_seed=2,
                         second_order=False) for s in ("uniform", "geometric", "random")}
    rho = {s: autocorrelation(f.waves.elevation(0.0, t), lag) for s, f in seas.items()}
    # The uniform grid's wave groups come back after 1 / df (the repetition).
    assert rho["uniform"] > 0.95
    assert abs(rho["geometric"]) < 0.3 and abs(rho["random"]) < 0.3


def test_the_default_sea_is_unchanged_by_the_options():
    a = WaveField(sea_state="JONSWAP", Hs=2.78, Tp=7.1, wave_seed=1)
    b = WaveField(sea_state="JONSWAP", Hs=2.78, Tp=7.1, wave_seed=1, frequency_spacing="uniform",
                  scale_to_Hs=False)
    assert np.array_equal(a.waves.amplitude, b.waves.amplitude)
    assert np.array_equal(a.waves.omega, np.linspace(0.5 / 7.1, 4.0 / 7.1, 100) * 2 * np.pi)


@pytest.mark.parametrize("kwargs, match", [(dict(frequency_spacing="log"), "frequency_spacing"),
                                           (dict(scale_to_Hs="yes"), "scale_to_Hs")])
def test_bad_sea_options_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        WaveField(**kwargs)
