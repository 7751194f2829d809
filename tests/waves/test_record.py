"""A measured elevation record and the linear sea fitted to it (components/waves/record.py)."""
import numpy as np
import pytest

from components.waves import record
from components.waves.field import WaveField
from components.waves.kinematics import WaveComponents
from components.waves.record import SeaDataError, check_record, fit_record, read_record
from components.waves.spectrum import bin_widths, buoy_spectrum

DEPTH = 54.0


def known_sea(span, seed=3, n_lo=15, n_hi=288):
    """A first-order W2-like sea on the DFT grid n / span of a record of that span."""
    f = np.arange(n_lo, n_hi + 1) / span
    S = np.interp(f, *buoy_spectrum("W2"))
    a = np.sqrt(2 * S * bin_widths(f))
    phase = np.random.default_rng(seed).uniform(0.0, 2 * np.pi, f.size)
    return f, a, phase


def elevation(f, a, phase, t):
    return np.cos(phase[None, :] - 2 * np.pi * t[:, None] * f[None, :]) @ a


@pytest.mark.parametrize("rate, start", [(2.0, 0.0), (1.28, 0.0), (10.0, 300.0)])
def test_a_record_of_a_known_sea_gives_back_its_amplitudes_and_phases(rate, start):
    span = 600.0
    f, a, phase = known_sea(span)
    t = start + np.arange(int(round(span * rate))) / rate
    rec = check_record(1000.0 + t - start, elevation(f, a, phase, t) + 0.25)   # own clock, an offset
    fit = fit_record(rec, depth=DEPTH, run_start=start, step=0.1)
    index = np.round(fit.frequency * span).astype(int)
    mine = np.isin(index, np.round(f * span).astype(int))
    np.testing.assert_allclose(fit.frequency[mine], f, rtol=1e-12)
    np.testing.assert_allclose(fit.amplitude[mine], a, atol=1e-12)
    np.testing.assert_allclose(np.angle(np.exp(1j * (fit.phase[mine] - phase))), 0.0, atol=1e-9)
    assert np.all(fit.amplitude[~mine] < 1e-12)
    assert fit.mean == pytest.approx(0.25, abs=1e-12)
    assert fit.residual < 1e-12 and not fit.resampled
    assert fit.span == pytest.approx(span)


def test_the_residual_is_what_the_band_leaves_out():
    """A 1.5 Hz ripple lies above the fitted band (F_MAX = 1 Hz): by Parseval the residual is its
    rms over the record's."""
    span, rate = 200.0, 10.0
    f, a, phase = known_sea(span, n_lo=5, n_hi=96)
    t = np.arange(int(span * rate)) / rate
    ripple = 0.05 * np.cos(2 * np.pi * 1.5 * t)
    z = elevation(f, a, phase, t) + ripple
    fit = fit_record(check_record(t, z), depth=DEPTH)
    assert fit.band[1] == record.F_MAX
    assert fit.residual == pytest.approx(np.std(ripple) / np.std(z), rel=1e-9)


def test_jittered_time_stamps_are_resampled_and_still_fit():
    span, rate = 300.0, 4.0
    f, a, phase = known_sea(span, n_lo=8, n_hi=120)
    t = np.arange(int(span * rate)) / rate
    t_irregular = t + np.random.default_rng(1).uniform(-0.05, 0.05, t.size) / rate
    t_irregular[0] = 0.0
    fit = fit_record(check_record(t_irregular, elevation(f, a, phase, t_irregular)), depth=DEPTH)
    assert fit.resampled
    assert fit.residual < 0.05       # linear interpolation of a wave sampled 4 times a second


def test_the_record_sea_at_the_buoy_and_at_the_vehicle():
    """The WaveField's record sea reproduces the record at the buoy and, away from it, is the
    known sea propagated with the finite-depth dispersion relation."""
    span = 400.0
    f, a, phase = known_sea(span, n_lo=10, n_hi=190)
    t = np.arange(int(span * 2)) / 2.0
    fit = fit_record(check_record(t, elevation(f, a, phase, t)), depth=DEPTH)
    field = WaveField(sea_state="record", record_components=(fit.frequency, fit.amplitude, fit.phase),
                      buoy_x=-20.0, second_order=True)     # second_order does not apply to a record
    assert not field.waves.second_order
    np.testing.assert_allclose(field.waves.elevation(-20.0, t), elevation(f, a, phase, t), atol=1e-9)
    truth = WaveComponents.from_omega(a, 2 * np.pi * f, phase, DEPTH, second_order=False)
    # the truth has its buoy at x = 0: at 80 m down-wave of the buoy at -20 m it is at x = 60 m
    np.testing.assert_allclose(field.waves.elevation(60.0, t), truth.elevation(80.0, t), atol=1e-9)


def test_a_csv_record_reads_by_its_units(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("# buoy 1\nelevation (m),t [s]\n" + "\n".join(f"{0.1 * i},{i * 0.5}" for i in range(200)))
    rec = read_record(path)
    np.testing.assert_allclose(rec.t, np.arange(200) * 0.5)
    np.testing.assert_allclose(rec.zeta, 0.1 * np.arange(200))


@pytest.mark.parametrize("t, z, match", [
    (np.arange(100.0) * 2.0, np.zeros(100), r"sampled every 2 s \(0.5 Hz\); a record needs a sample rate of at least 1 Hz"),
    (np.r_[np.arange(50) * 0.5, 30.0 + np.arange(50) * 0.5], np.ones(100), r"sample 50: 5.5 s without a sample after t = 24.5 s .* a gap"),
    (np.arange(100.0), np.r_[np.ones(40), np.nan, np.ones(59)], r"sample 40: the elevation is nan: a gap"),
    (np.r_[np.arange(10.0), 8.5, np.arange(11.0, 20.0)], np.ones(20), r"sample 10: the time 8.5 s does not increase"),
    (np.array([0.0]), np.array([1.0]), "1 sample"),
])
def test_bad_records_are_refused_naming_the_sample(t, z, match):
    with pytest.raises(SeaDataError, match=match):
        check_record(t, z)


def test_a_csv_gap_names_its_line(tmp_path):
    path = tmp_path / "r.csv"
    rows = [f"{i * 0.5},0.1" for i in range(100)]
    rows[37] = f"{37 * 0.5},"
    path.write_text("time [s],elevation [m]\n" + "\n".join(rows))
    with pytest.raises(SeaDataError, match="line 39: the elevation is nan: a gap"):
        read_record(path)


def test_a_span_needing_more_components_than_the_fmu_holds_is_refused():
    t = np.arange(0.0, 3000.0, 0.5)
    z = np.sin(2 * np.pi * 0.1 * t)
    with pytest.raises(SeaDataError, match=f"needs .* components .* at most {record.COMPONENTS_MAX}"):
        fit_record(check_record(t, z), depth=DEPTH)
    assert fit_record(check_record(t, z), depth=DEPTH, run_span=600.0).span == pytest.approx(600.0)
