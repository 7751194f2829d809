"""NDBC and CDIP spectral files, written here from known spectra after the formats'
documentation (examples/data/make_examples.py), read through the buoy extra (wavespectra)."""
import builtins
import datetime as dt
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from components.waves import measured
from components.waves.measured import SeaDataError, read_spectrum
from components.waves.spectrum import jonswap, significant_height

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("make_examples", ROOT / "examples" / "data" / "make_examples.py")
make = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make)

try:
    import wavespectra  # noqa: F401
    import netCDF4  # noqa: F401
    HAVE_EXTRA = True
except ImportError:
    HAVE_EXTRA = False
needs_extra = pytest.mark.skipif(not HAVE_EXTRA, reason="the buoy extra (wavespectra, netCDF4) is not "
                                 'installed: pip install -e ".[buoy]"')

TIMES = (dt.datetime(2023, 1, 1, 0, 40), dt.datetime(2023, 1, 1, 1, 40), dt.datetime(2023, 1, 1, 2, 40))
SEAS = ((2.0, 8.0), (3.0, 10.0), (4.0, 12.0))


def known(f, decimals=2):
    """Three JONSWAP spectra on ``f``, rounded as the file holds them."""
    return np.array([np.round(jonswap(f, hs, tp), decimals) for hs, tp in SEAS])


@needs_extra
@pytest.mark.parametrize("variant, stamp", [("historical", "2023-01-01 01:40"), ("old", "2023-01-01 01:00"),
                                            ("realtime", "2023-01-01T01:40:00Z")])
def test_an_ndbc_file_reads_back_the_spectrum_it_was_written_from(tmp_path, variant, stamp):
    f = make.NDBC_FREQUENCIES
    S = known(f)
    path = tmp_path / "41001.txt"
    path.write_text(make.ndbc_text(TIMES, f, S, variant))
    got = read_spectrum(path, stamp, depth=54.0, step=0.1)
    # the realtime files print the frequency to three decimals (0.0325 as 0.033)
    want_f = np.array([float(f"{x:.3f}") for x in f]) if variant == "realtime" else f
    np.testing.assert_array_equal(got.f, want_f)
    np.testing.assert_array_equal(got.S, S[1])
    assert got.format == "ndbc" and got.n_spectra == 3
    assert got.time == ("2023-01-01 01:00" if variant == "old" else "2023-01-01 01:40")
    assert got.Hs == pytest.approx(significant_height(want_f, S[1]), rel=1e-12)
    assert got.Tp == pytest.approx(1.0 / want_f[np.argmax(S[1])], rel=1e-12)


@needs_extra
def test_ndbc_missing_values_and_the_choice_of_time_are_named(tmp_path):
    f = make.NDBC_FREQUENCIES
    S = known(f)
    S[2, 12] = 999.0                       # NDBC's missing-value mark
    path = tmp_path / "41001.txt"
    path.write_text(make.ndbc_text(TIMES, f, S))
    with pytest.raises(SeaDataError, match=r"holds 3 spectra, 2023-01-01 00:40 to 2023-01-01 02:40 UTC; "
                                           r"pick one with \[sea\] spectrum_time"):
        read_spectrum(path, depth=54.0)
    with pytest.raises(SeaDataError, match=r"no spectrum at spectrum_time = '2023-01-01 03:40'"):
        read_spectrum(path, "2023-01-01 03:40", depth=54.0)
    with pytest.raises(SeaDataError, match=r"0.0875 Hz: the density reads 999.0, NDBC's mark of a missing value"):
        read_spectrum(path, "2023-01-01 02:40", depth=54.0)
    with pytest.raises(SeaDataError, match="not a date and time"):
        read_spectrum(path, "yesterday", depth=54.0)
    assert read_spectrum(path, "2023-01-01 00:40", depth=54.0).S[12] == S[0, 12]


@needs_extra
def test_a_cdip_file_reads_back_the_spectrum_it_was_written_from(tmp_path):
    f = make.CDIP_FREQUENCIES
    S = known(f, decimals=6).astype(np.float32)
    path = tmp_path / "067p1_historic.nc"
    make.write_cdip(path, TIMES, f, S)
    got = read_spectrum(path, "2023-01-01 02:40", depth=54.0, step=0.1)
    np.testing.assert_array_equal(got.f, f)                 # the decimals, not float32's 0.0249999
    np.testing.assert_array_equal(got.S, S[2].astype(float))
    assert got.format == "cdip" and got.time == "2023-01-01 02:40"


def test_without_the_extra_the_error_names_it(tmp_path, monkeypatch):
    path = tmp_path / "41001.txt"
    path.write_text(make.ndbc_text(TIMES, make.NDBC_FREQUENCIES, known(make.NDBC_FREQUENCIES)))
    real = builtins.__import__

    def no_wavespectra(name, *args, **kwargs):
        if name.split(".")[0] == "wavespectra":
            raise ImportError("No module named 'wavespectra'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_wavespectra)
    with pytest.raises(SeaDataError, match=r"needs the optional extra 'buoy' \(wavespectra\): "
                                           r"pip install -e \"\.\[buoy\]\""):
        read_spectrum(path, "2023-01-01 00:40", depth=54.0)


def test_the_example_files_are_what_make_examples_writes():
    for name, text in make.FILES.items():
        assert (ROOT / "examples" / "data" / name).read_text() == text(), name


@needs_extra
def test_the_example_buoy_files_hold_the_w2_spectrum():
    for name, f in (("w2_ndbc.txt", make.NDBC_FREQUENCIES), ("w2_cdip.nc", make.CDIP_FREQUENCIES)):
        for time, scale in zip(TIMES, make.SCALES):
            got = read_spectrum(ROOT / "examples" / "data" / name, time.isoformat(), depth=54.0)
            np.testing.assert_allclose(got.S, scale * make.w2_on(f), atol=0.005 if name.endswith("txt") else 1e-6)
