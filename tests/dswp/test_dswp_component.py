"""DSWP as a Component: warm-up, ports, update interval, buoy noise, state restore, bad input."""
import json

import numpy as np
import pytest

from components.dswp import DSWP

from . import seas
from .seas import DT, on_bin_sea, x_hat

T_M = 4.0       # 40 samples: short records keep these tests fast
BUOY = 48.0     # 2 m up-wave of the vehicle, so that a 4 s record gives a window (0.25-1 Hz)


def small(**kw):
    return DSWP(**{"record_length": T_M, "f_min": 0.25, "f_max": 1.0, "N": 5, "buoy_x": BUOY,
                   **kw})


def fill(p, s, t0, n):
    return seas.fill(p, s, t0, n, buoy_x=BUOY)


def inputs(s, t, state=None):
    return seas.inputs(s, t, state, buoy_x=BUOY)


def sea():
    return on_bin_sea(T_M, f_lo=0.25, f_hi=1.0, Tp=2.0)


def test_before_the_record_is_full_outputs_are_zero_and_fill_grows():
    p, s = small(max_horizon=8), sea()
    J = p.n_samples
    for k in range(J - 1):
        out = p.output(k * DT, inputs(s, k * DT))
        assert out["record_fill"][0] == pytest.approx((k + 1) / J)
        for name in ("tau_pred", "zeta_pred", "v_p_pred", "window_start", "window_end",
                     "preview_valid"):
            assert not np.any(out[name]), name
        p.advance(k * DT, DT, inputs(s, k * DT))
    out = p.output((J - 1) * DT, inputs(s, (J - 1) * DT))
    assert out["record_fill"][0] == 1.0 and out["preview_valid"][0] == 1.0
    # port sizes and rows beyond N
    assert out["tau_pred"].shape == (27,) and out["zeta_pred"].shape == (9,)
    assert np.any(out["tau_pred"][:18]) and not np.any(out["tau_pred"][18:])
    assert np.any(out["zeta_pred"][:6]) and not np.any(out["zeta_pred"][6:])


def test_output_is_side_effect_free_and_feeds_through_the_current_sample():
    p, s = small(), sea()
    t = fill(p, s, 0.0, p.n_samples - 1)
    a = p.output(t, inputs(s, t))
    b = p.output(t, inputs(s, t))
    for name in a:
        assert np.array_equal(a[name], b[name])
    other = inputs(s, t)
    other["zeta_buoy"] = other["zeta_buoy"] + 0.5
    assert not np.array_equal(p.output(t, other)["zeta_pred"], a["zeta_pred"])
    moved = inputs(s, t, x_hat(x=55.0))
    assert not np.array_equal(p.output(t, moved)["zeta_pred"], a["zeta_pred"])


def test_update_interval_keeps_predicting_between_updates():
    s = sea()
    every = small(estimator="fft", amplitude_threshold=0.0)
    lazy = small(estimator="fft", amplitude_threshold=0.0, update_interval=7)
    t = fill(every, s, 3.0, every.n_samples - 1)
    fill(lazy, s, 3.0, lazy.n_samples - 1)
    for k in range(15):
        a, b = every.output(t, inputs(s, t)), lazy.output(t, inputs(s, t))
        # an on-bin sea: the stored components stay exact as they are propagated in time
        np.testing.assert_allclose(b["zeta_pred"], a["zeta_pred"], atol=1e-6)
        truth = s.elevation(50.0, t + np.arange(6) * DT)
        np.testing.assert_allclose(b["zeta_pred"], truth, atol=1e-6)
        for p in (every, lazy):
            p.advance(t, DT, inputs(s, t))
        t += DT


def test_buoy_noise_is_seeded_and_has_its_standard_deviation():
    s = sea()
    runs = []
    for seed in (4, 4, 5):
        p = small(record_length=40.0, f_min=0.03, f_max=0.5, noise_std=0.05, noise_seed=seed)
        t = fill(p, s, 0.0, p.n_samples - 1)
        runs.append(p.record(0.0)[:-1] - s.elevation(BUOY, np.arange(p.n_samples - 1) * DT))
    assert np.array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])
    assert np.std(runs[0]) == pytest.approx(0.05, rel=0.1)


@pytest.mark.parametrize("kw", [{}, {"update_interval": 3, "estimator": "fft"},
                                {"noise_std": 0.02, "noise_seed": 9}])
def test_state_restore_is_bit_identical(kw):
    s = sea()
    p = small(**kw)
    t = fill(p, s, 0.0, p.n_samples + 2)
    saved = json.loads(json.dumps(p.get_state()))
    q = small(**kw)
    q.set_state(saved)
    for k in range(8):
        a, b = p.output(t, inputs(s, t)), q.output(t, inputs(s, t))
        for name in a:
            assert np.array_equal(a[name], b[name]), name
        p.advance(t, DT, inputs(s, t))
        q.advance(t, DT, inputs(s, t))
        t += DT


def test_relative_velocity_at_rest_equals_the_absolute_form():
    s = sea()
    a, b = small(), small(relative_velocity=True)
    t = fill(a, s, 0.0, a.n_samples - 1)
    fill(b, s, 0.0, b.n_samples - 1)
    np.testing.assert_allclose(b.output(t, inputs(s, t))["tau_pred"],
                               a.output(t, inputs(s, t))["tau_pred"], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("kw, word", [
    ({"record_length": 0.0}, "record_length"), ({"record_length": -5.0}, "record_length"),
    ({"record_length": 4.05}, "record_length"), ({"dt": 0.0}, "dt"),
    ({"water_depth": 0.0}, "water_depth"), ({"water_depth": -54.0}, "water_depth"),
    ({"estimator": "welch"}, "estimator"), ({"dispersion": "shallow"}, "dispersion"),
    ({"window_velocity": "celerity"}, "window_velocity"), ({"N": 6, "max_horizon": 5}, "N"),
    ({"N": -1}, "N"), ({"f_min": 0.5, "f_max": 0.3}, "f_max"), ({"f_max": 6.0}, "f_max"),
    ({"amplitude_threshold": 1.5}, "amplitude_threshold"), ({"noise_std": -0.1}, "noise_std"),
    ({"update_interval": 0}, "update_interval"), ({"second_order": "yes"}, "second_order"),
    ({"buoy_x": float("nan")}, "buoy_x"), ({"params": None}, "params"),
])
def test_bad_parameters_raise_naming_them(kw, word):
    with pytest.raises(ValueError, match=word):
        small(**kw)


def test_bad_inputs_and_state_raise_naming_them():
    p, s = small(), sea()
    good = inputs(s, 0.0)
    with pytest.raises(ValueError, match="zeta_buoy"):
        p.output(0.0, {**good, "zeta_buoy": np.array([np.nan])})
    with pytest.raises(ValueError, match="x_hat"):
        p.output(0.0, {**good, "x_hat": np.zeros(3)})
    with pytest.raises(ValueError, match="x_hat"):
        p.advance(0.0, DT, {**good, "x_hat": np.array([50, 8, np.inf, 0, 0, 0.0])})
    with pytest.raises(ValueError, match="zeta_buoy"):
        p.output(0.0, {"x_hat": good["x_hat"]})
    with pytest.raises(ValueError, match="h"):
        p.advance(0.0, 0.2, good)
    with pytest.raises(ValueError, match="buffer"):
        p.set_state({"buffer": [0.0], "count": 0, "components": None})
    with pytest.raises(ValueError, match="count"):
        p.set_state({**p.get_state(), "count": -1})
    with pytest.raises(ValueError, match="components"):
        p.set_state({**p.get_state(), "components": {"amplitude": [1.0]}})
    # a vehicle estimated above the surface, where the load model ends: no preview (the
    # controllers then run without it), where below it the same record gives one
    t = fill(p, s, 0.0, p.n_samples - 1)
    above = p.output(t, inputs(s, t, x_hat(depth=-1.0)))
    below = p.output(t, inputs(s, t, x_hat(depth=1.0)))
    assert above["preview_valid"][0] == 0.0 and not above["tau_pred"].any()
    assert below["tau_pred"].any()
