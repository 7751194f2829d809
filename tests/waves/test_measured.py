"""Measured spectra from files (components/waves/measured.py): the CSV reader, the checks,
Hs and Tp against the field's library (MHKiT) and against closed forms."""
import math

import numpy as np
import pytest

from components.waves import dispersion, measured
from components.waves.field import WaveField
from components.waves.measured import SeaDataError, check_spectrum, read_spectrum
from components.waves.spectrum import bin_widths, buoy_spectrum, jonswap

DEPTH = 54.0


def write(path, text):
    path.write_text(text)
    return path


def w2_csv(tmp_path, header="frequency [Hz],density [m^2/Hz]"):
    f, S = buoy_spectrum("W2")
    rows = "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(f, S))
    return write(tmp_path / "w2.csv", f"# the W2 spectrum\n{header}\n{rows}\n")


def test_a_csv_of_the_builtin_w2_reads_back_its_doubles_and_synthesises_its_sea(tmp_path):
    got = read_spectrum(w2_csv(tmp_path), depth=DEPTH, step=0.1)
    f, S = buoy_spectrum("W2")
    np.testing.assert_array_equal(got.f, f)
    np.testing.assert_array_equal(got.S, S)
    assert got.format == "csv" and got.time is None
    # the data README's peak period of W2; Hs over the bins of a synthesised sea (spectrum.py)
    assert got.Tp == pytest.approx(9.52, abs=0.005)
    assert got.Hs == pytest.approx(3.256, abs=5e-4)
    a = WaveField(sea_state="W2", wave_seed=3).waves
    b = WaveField(sea_state="spectrum", measured_spectrum=(got.f, got.S), wave_seed=3).waves
    t = np.arange(0.0, 50.0, 0.1)
    np.testing.assert_array_equal(a.elevation(50.0, t), b.elevation(50.0, t))


@pytest.mark.parametrize("header", ["frequency_hz,spectral_density_m2_per_hz", "f (Hz), S (m2/Hz)",
                                    "label,S [m²/Hz],freq [hz]"])
def test_columns_are_found_by_the_units_the_header_names(tmp_path, header):
    f, S = buoy_spectrum("W2")
    cells = [h.strip() for h in header.split(",")]
    rows = []
    for a, b in zip(f, S):
        row = {"label": "x"}
        for c in cells:
            if "hz" in c.lower() and "m" not in c.lower().replace("hz", ""):
                row[c] = repr(float(a))
            elif c != "label":
                row[c] = repr(float(b))
        rows.append(",".join(row[c] for c in cells))
    path = write(tmp_path / "s.csv", header + "\n" + "\n".join(rows) + "\n")
    got = read_spectrum(path, depth=DEPTH)
    np.testing.assert_array_equal(got.f, f)
    np.testing.assert_array_equal(got.S, S)


@pytest.mark.parametrize("header, match", [
    ("frequency,density", r"must name a column in Hz and one in m\^2/Hz.*'frequency' \(no unit\)"),
    ("omega [rad/s],density [m^2/Hz]", r"'omega \[rad/s\]' \(unit rad/s\)"),
    ("f [Hz],S [m^2/Hz],S2 [m2/Hz]", "both have the unit m\\^2/Hz"),
])
def test_a_header_without_the_units_is_refused_naming_what_it_has(tmp_path, header, match):
    path = write(tmp_path / "s.csv", header + "\n0.1,1.0,1.0\n")
    with pytest.raises(SeaDataError, match=match):
        read_spectrum(path, depth=DEPTH)


def spectrum_rows(tmp_path, rows):
    body = "\n".join(rows)
    return write(tmp_path / "bad.csv", f"frequency [Hz],density [m^2/Hz]\n{body}\n")


GOOD = [f"{0.05 + 0.02 * i:.2f},{1.0 + i}" for i in range(10)]


@pytest.mark.parametrize("change, match", [
    ({3: "0.11,nan"}, r"line 5: the density is nan \(not finite"),
    ({3: "0.11,"}, r"line 5: the density is nan"),
    ({3: "0.11,inf"}, r"line 5: the density is inf"),
    ({3: "0.11,-0.5"}, r"line 5: the density at 0.11 Hz is -0.5 m\^2/Hz; a variance density is >= 0"),
    ({3: "0.09,1.0"}, r"line 5: the frequency 0.09 Hz does not increase \(after 0.09 Hz at line 4\)"),
    ({3: "0.11,abc"}, r"line 5: 'density \[m\^2/Hz\]' is 'abc', not a number"),
    ({0: "0.01,1.0"}, r"line 2: the bin at 0.01 Hz holds energy .* below 0.02097 Hz, the shallow-water"),
    ({9: "5.0,1.0"}, r"line 11: the bin at 5.0 Hz holds energy .* at or above 5 Hz, the Nyquist"),
])
def test_bad_data_is_refused_naming_the_line_and_the_value(tmp_path, change, match):
    rows = list(GOOD)
    for i, row in change.items():
        rows[i] = row
    with pytest.raises(SeaDataError, match=match):
        read_spectrum(spectrum_rows(tmp_path, rows), depth=DEPTH, step=0.1)


def test_too_few_or_too_many_bins_and_no_energy_are_refused(tmp_path):
    with pytest.raises(SeaDataError, match="7 bins; a spectrum needs at least 8"):
        read_spectrum(spectrum_rows(tmp_path, GOOD[:7]), depth=DEPTH)
    f = np.linspace(0.03, 0.5, measured.SPECTRUM_BINS_MAX + 1)
    with pytest.raises(SeaDataError, match=f"at most {measured.SPECTRUM_BINS_MAX}"):
        check_spectrum(f, np.ones_like(f), depth=DEPTH)
    with pytest.raises(SeaDataError, match="every density is 0"):
        check_spectrum(f[:10], np.zeros(10), depth=DEPTH)


def test_a_bin_without_energy_may_lie_outside_the_band():
    """NDBC's first bin (0.02 Hz) lies below the band of a 54 m site; empty, it is harmless."""
    f = np.array([0.02, 0.0325, 0.0375, 0.0425, 0.05, 0.06, 0.08, 0.1, 0.12])
    S = np.array([0.0, 0.1, 0.3, 0.5, 1.0, 2.0, 3.0, 2.0, 1.0])
    check_spectrum(f, S, depth=DEPTH, step=0.1)
    S[0] = 0.01
    with pytest.raises(SeaDataError, match="bin 0: the bin at 0.02 Hz holds energy"):
        check_spectrum(f, S, depth=DEPTH, step=0.1)


def test_the_band_follows_the_dispersion_relation():
    """The lower bound is where k d = pi/10 (d/L = 1/20) on the site's depth, by the exact
    dispersion relation; deeper water supports lower frequencies."""
    for d in (10.0, 54.0, 200.0):
        lo = dispersion.shallow_water_frequency(d)
        k = dispersion.wavenumber(2 * np.pi * lo, d)
        assert k * d == pytest.approx(math.pi / 10, rel=1e-12)
    assert dispersion.shallow_water_frequency(200.0) < dispersion.shallow_water_frequency(54.0)
    assert dispersion.shallow_water_frequency(math.inf) == 0.0


def test_hs_and_tp_against_closed_forms():
    """Pierson-Moskowitz on a fine uniform grid: m0 = Hs^2 / 16 (its integral) and the peak at
    1 / Tp; the bin sum of a uniform grid is df sum S (every bin df wide)."""
    f = np.linspace(0.02, 2.0, 19_801)
    S = jonswap(f, Hs=2.5, Tp=8.0, gamma=1.0)
    got = measured.MeasuredSpectrum(f, S, "pm", "csv")
    assert got.Hs == pytest.approx(4 * math.sqrt((f[1] - f[0]) * S.sum()), rel=1e-12)
    assert got.Hs == pytest.approx(2.5, rel=1e-4)
    assert got.Tp == pytest.approx(8.0, abs=1e-3)


def _mhkit():
    try:
        from mhkit.wave import resource
    except ImportError as exc:
        pytest.skip(f"MHKiT is not installed (not in the test extra: mhkit[wave] adds ~530 MB and 49 packages, docs/choices.md): {exc}")
    return resource


@pytest.mark.parametrize("gamma", [1.0, 3.3])
def test_jonswap_hs_and_tp_equal_mhkits(gamma):
    """MHKiT's JONSWAP has the same shape (the ratio is one constant over f); its scale is
    Goda's C = 1 - 0.287 ln gamma (ours integrates to Hs^2 / 16 exactly), equal at gamma = 1.
    Its Hs (IEC 62600-101's m0 with the bin widths given) and Tp are ours to rounding."""
    resource = _mhkit()
    import pandas as pd
    f = np.linspace(0.03, 0.6, 300)
    ours = jonswap(f, Hs=3.0, Tp=9.0, gamma=gamma)
    theirs = resource.jonswap_spectrum(f, 9.0, 3.0, gamma=gamma).iloc[:, 0].to_numpy()
    ratio = ours / theirs
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)
    if gamma == 1.0:
        assert ratio[0] == pytest.approx(1.0, rel=1e-12)
    else:
        assert ratio[0] == pytest.approx(1.0, abs=0.01)
    S = pd.Series(ours, index=pd.Index(f, name="Frequency"))
    got = measured.MeasuredSpectrum(f, ours, "j", "csv")
    hs = float(np.ravel(resource.significant_wave_height(S, frequency_bins=bin_widths(f)))[0])
    tp = float(np.ravel(resource.peak_period(S))[0])
    assert got.Hs == pytest.approx(hs, rel=1e-12)
    assert got.Tp == pytest.approx(tp, rel=1e-12)
