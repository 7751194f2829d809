"""Sensors: noise statistics, determinism from (seed, k), independence of history."""
import numpy as np
import pytest

from components.vehicle.model import Vehicle
from components.vehicle.sensors import SIGMA_DEFAULT, Sensors


def test_sample_std_matches_sigma():
    s = Sensors(seed=7)
    n = 4000
    noise = np.array([s.noise(k) for k in range(n)])
    # relative standard error of a sample std is 1/sqrt(2 n) = 1.1 %: allow 4.5 of them
    np.testing.assert_allclose(noise.std(axis=0, ddof=1), SIGMA_DEFAULT, rtol=0.05)
    assert np.all(np.abs(noise.mean(axis=0)) < 4.5 * SIGMA_DEFAULT / np.sqrt(n))
    corr = np.corrcoef(noise.T)
    assert np.all(np.abs(corr[np.triu_indices(6, 1)]) < 4.5 / np.sqrt(n))


def test_same_seed_same_noise_other_seed_other_noise():
    a, b, c = Sensors(seed=3), Sensors(seed=3), Sensors(seed=4)
    for k in (0, 1, 17, 6000):
        np.testing.assert_array_equal(a.noise(k), b.noise(k))
        assert not np.any(a.noise(k) == c.noise(k))


def test_kth_draw_is_independent_of_history():
    s = Sensors(seed=11)
    fresh = Sensors(seed=11).noise(42)
    for k in range(100):          # any history of draws before
        s.noise(k)
    np.testing.assert_array_equal(s.noise(42), fresh)
    np.testing.assert_array_equal(Sensors(seed=11).noise(42), fresh)


def test_measure_adds_noise_and_zero_sigma_is_exact():
    x = np.array([50.0, 8.0, 0.1, 0.2, -0.1, 0.05])
    np.testing.assert_array_equal(Sensors(sigma=np.zeros(6)).measure(x, 5), x)
    s = Sensors(seed=2)
    np.testing.assert_array_equal(s.measure(x, 5), x + s.noise(5))


@pytest.mark.parametrize("kwargs,name", [({"sigma": [0.1, 0.01, -0.01, 0.01, 0.01, 0.01]}, "sigma"),
                                         ({"sigma": [0.1, 0.01]}, "sigma"),
                                         ({"sigma": [np.nan] * 6}, "sigma"),
                                         ({"seed": -1}, "noise_seed"),
                                         ({"seed": 1.5}, "noise_seed")])
def test_bad_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        Sensors(**kwargs)


def test_the_noise_is_a_function_of_time_on_the_sample_grid():
    """The measurement at an instant does not depend on how the master stepped there: sample
    k holds from k T to (k + 1) T, with t_k = k h rounding tolerated."""
    s = Sensors(seed=3, sample_time=0.1)
    assert [s.sample_index(t) for t in (0.0, 0.05, 0.1 - 1e-12, 0.1, 0.15, 0.3)] == [0, 0, 1, 1, 1, 3]
    assert s.sample_index(sum([0.1] * 7)) == 7          # 0.7000000000000001
    assert s.sample_index(0.1 * 3) == 3                # 0.30000000000000004
    two_halves = Vehicle(noise_seed=3)
    one_step = Vehicle(noise_seed=3)
    two_halves.advance(0.0, 0.05)
    two_halves.advance(0.05, 0.05)
    one_step.advance(0.0, 0.1)
    a, b = two_halves.output(0.1)["y"], one_step.output(0.1)["y"]
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)   # same draw; RK4 differences only
    assert not np.array_equal(one_step.output(0.1)["y"], Vehicle(noise_seed=3).output(0.0)["y"])
