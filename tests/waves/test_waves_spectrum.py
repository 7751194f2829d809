"""Measured buoy spectra, JONSWAP, bin widths and m0."""
import numpy as np
import pytest
from scipy import integrate

from components.waves.spectrum import (BUOY_CASES, bin_edges, bin_widths, buoy_spectrum,
                                       jonswap, m0, significant_height)

# The data's own statement (docs/reference/data.md): trapezoidal 4 sqrt(m0) and 1/f_peak of
# the listed bins.
README_HM0 = {"W1": 2.85, "W2": 3.25, "W3": 3.31}
README_TP = {"W1": 7.14, "W2": 9.52, "W3": 11.11}


@pytest.mark.parametrize("case", BUOY_CASES)
def test_buoy_spectrum_matches_data_readme(case):
    f, S = buoy_spectrum(case)
    assert f.shape == S.shape == (27,)
    assert 4 * np.sqrt(integrate.trapezoid(S, f)) == pytest.approx(README_HM0[case], abs=0.005)
    assert significant_height(f, S, method="trapezoid") == pytest.approx(README_HM0[case],
                                                                          abs=0.005)
    assert 1.0 / f[np.argmax(S)] == pytest.approx(README_TP[case], abs=0.005)
    # the bin-width m0 (that of a synthesised sea) differs only by half end bins
    assert m0(f, S) == pytest.approx(m0(f, S, method="trapezoid"), rel=0.01)


def test_buoy_spectrum_returns_copies():
    f, S = buoy_spectrum("W1")
    S[:] = 0.0
    assert buoy_spectrum("W1")[1].max() > 1.0


def test_unknown_case_names_it_and_lists_valid():
    with pytest.raises(ValueError, match=r"'W4'.*W1.*W2.*W3"):
        buoy_spectrum("W4")


def test_bin_widths_by_hand_non_uniform():
    # midpoints 1.5 and 3; outer bins closed symmetrically about 1 and 4
    np.testing.assert_allclose(bin_edges([1.0, 2.0, 4.0]), [0.5, 1.5, 3.0, 5.0])
    np.testing.assert_allclose(bin_widths([1.0, 2.0, 4.0]), [1.0, 1.5, 2.0])


def test_bin_widths_partition_the_band():
    f, _ = buoy_spectrum("W2")
    e = bin_edges(f)
    assert np.all((e[:-1] < f) & (f < e[1:]))       # each frequency inside its own bin
    assert bin_widths(f).sum() == pytest.approx(e[-1] - e[0])
    uniform = np.linspace(0.05, 0.5, 10)
    np.testing.assert_allclose(bin_widths(uniform), 0.05)


def test_m0_exact_for_piecewise_constant_spectrum():
    """S constant on each bin: sum S_i df_i is the exact integral over the bins."""
    f = np.array([0.1, 0.12, 0.15, 0.2])
    S = np.array([1.0, 3.0, 2.0, 0.5])
    e = bin_edges(f)
    exact = sum(s * (hi - lo) for s, lo, hi in zip(S, e[:-1], e[1:]))
    assert m0(f, S) == pytest.approx(exact, rel=1e-14)


@pytest.mark.parametrize("f", [[0.1], [0.2, 0.1], [0.1, 0.1], [-0.1, 0.2], [0.1, np.nan]])
def test_bad_frequencies_raise(f):
    with pytest.raises(ValueError, match="f must"):
        bin_widths(f)


@pytest.mark.parametrize("gamma", [1.0, 3.3, 7.0])
def test_jonswap_has_requested_hs_and_peak(gamma):
    f = np.linspace(1e-3, 3.0, 300_001)
    S = jonswap(f, Hs=2.5, Tp=8.0, gamma=gamma)
    assert 4 * np.sqrt(integrate.trapezoid(S, f)) == pytest.approx(2.5, rel=1e-4)
    assert f[np.argmax(S)] == pytest.approx(1 / 8.0, abs=2e-5)


def test_jonswap_gamma_one_is_pierson_moskowitz():
    f = np.linspace(0.03, 1.0, 200)
    Hs, Tp = 3.0, 9.0
    fp = 1 / Tp
    pm = 5 / 16 * Hs**2 * fp**4 * f**-5 * np.exp(-1.25 * (fp / f) ** 4)
    np.testing.assert_allclose(jonswap(f, Hs, Tp, gamma=1.0), pm, rtol=1e-8)


@pytest.mark.parametrize("kwargs, name", [
    (dict(Hs=0.0, Tp=8.0), "Hs"), (dict(Hs=-1.0, Tp=8.0), "Hs"),
    (dict(Hs=2.0, Tp=0.0), "Tp"), (dict(Hs=2.0, Tp=-3.0), "Tp"),
    (dict(Hs=2.0, Tp=8.0, gamma=0.5), "gamma"), (dict(Hs=np.nan, Tp=8.0), "Hs"),
])
def test_jonswap_bad_input_names_it(kwargs, name):
    with pytest.raises(ValueError, match=name):
        jonswap(np.array([0.1, 0.2]), **kwargs)
