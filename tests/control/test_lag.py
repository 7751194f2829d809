"""Lag compensation of the controllers (``components.control.lag``, parameter ``lag_steps``).

* ``lag_steps = 0`` is the controller without the option, bit for bit;
* the limit case derived in the module docstring: no waves, no noise, the loop at rest in
  equilibrium before t_0 (neutral buoyancy), the estimate the true state ``L - 1`` steps late
  and the command applied one step late (``nmpc_loop.run(exchange="jacobi")``): the
  compensated controller's trajectory is the undelayed controller's exactly, for the C-PD
  and the FF on a constant reference and for the NMPC on the square (its horizon shift is
  exact at corners too); at the square's corners the C-PD's and FF's one-step extrapolation
  of the reference is not, and the compensated loop still tracks the undelayed one far
  better than the uncompensated delayed loop;
* the unknown-load estimate, the state round trip and the parameter checks.
"""
import json

import numpy as np
import pytest

from components.control import nmpc_loop as loop
from components.control.cpd import PREVIOUS_GAINS, CascadedPD
from components.control.ff import FeedForward
from components.control.lag import LagPredictor
from components.control.nmpc import NMPC
from components.parameters import TABLE_II
from components.reference.square import SquareMission
from components.vehicle.model import Vehicle, numeric_transition
from components.vehicle.thrusters import tau_max
from components.waves.field import WaveField

NEUTRAL = TABLE_II.with_(B=TABLE_II.W)     # at rest with mu = 0 the vehicle stays put
X0 = np.array([49.5, 8.3, 0.0, 0.0, 0.0, 0.0])
STATION = SquareMission(mission_start=100.0, horizon=50)   # the constant point (50, 8, 0)
SQUARE = SquareMission(start_x=50.0, start_depth=8.0, side=1.0, mission_start=2.0,
                       mission_duration=20.0, horizon=50)
RETUNED = dict(Q=(250.0, 250.0, 5.0e4), P=(250.0, 250.0, 5.0e4))
ZERO_PREVIEW = loop.constant_preview(np.zeros(3), 1)
JACOBI = dict(exchange="jacobi", estimate_delay=1)   # what our Jacobi master delivers


def vehicle(params=NEUTRAL, x0=X0):
    return Vehicle(x0=x0, sigma=np.zeros(6), params=params)


# The lag tests run the previous default gains (components.control.cpd "previous"): the
# values below were recorded with them, and the uncompensated delayed loop they compare
# against stays stable with them (the designed gains need lag_steps under Jacobi).
def cpd(lag, params=NEUTRAL):
    return CascadedPD(params=params, lag_steps=lag, **PREVIOUS_GAINS)


def ff(lag, params=NEUTRAL):
    return FeedForward(params=params, lag_steps=lag, **PREVIOUS_GAINS)


def deviation(a, b):
    return np.abs(a.x - b.x).max(axis=0)


# ---------------------------------------------------------------------------- off = today
SHORT_WAVES = dict(n_steps=80)
# Final states of the loop below computed with the controllers as they were before the
# option existed (commit d1d311c); the tolerance only absorbs a platform's rounding.
BEFORE = {
    "cpd": [51.08599021743156, 7.794423733276763, 0.003415945085750866, 0.17638133396620265,
            -0.03056127041578509, 0.010172849575431877],
    "ff": [50.97621230055272, 7.914353222140879, -0.001154195608782291, 0.047677394540763376,
           -0.12167129831379159, -0.0033645519983541137],
    "nmpc": [50.99959301636718, 7.798954785019255, 1.0437292581949557e-05, 0.0005786818072656631,
             -0.19806181016303842, -5.7739204528220434e-05],
}


@pytest.mark.parametrize("name", ["cpd", "ff", "nmpc"])
def test_lag_steps_zero_is_the_controller_without_the_option(name):
    sea = WaveField(sea_state="W2", wave_seed=3)
    rows = {"cpd": None, "ff": 1, "nmpc": 51}[name]

    def make(**kw):
        if name == "cpd":
            return CascadedPD(**PREVIOUS_GAINS, **kw)
        if name == "ff":
            return FeedForward(**PREVIOUS_GAINS, **kw)
        return NMPC(timing=False, codegen=False, **kw)

    def go(c):
        return loop.run(c, SQUARE, SHORT_WAVES["n_steps"], disturbance=loop.wave_disturbance(sea),
                        preview=None if rows is None else loop.wave_preview(sea, rows))

    plain, off = make(), make(lag_steps=0)
    a, b = go(plain), go(off)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.mu, b.mu)
    np.testing.assert_allclose(b.x[-1], BEFORE[name], rtol=1e-9, atol=1e-12)
    assert "lag" not in off.get_state() and set(off.get_state()) == set(plain.get_state())


# ---------------------------------------------------------------------------- the limit case
@pytest.mark.parametrize("make, preview", [(cpd, None), (ff, ZERO_PREVIEW)], ids=["cpd", "ff"])
def test_compensated_delayed_loop_is_the_undelayed_loop_exactly(make, preview):
    n = 200
    undelayed = loop.run(make(0), STATION, n, vehicle=vehicle(), preview=preview)
    delayed = loop.run(make(0), STATION, n, vehicle=vehicle(), preview=preview, **JACOBI)
    compensated = loop.run(make(2), STATION, n, vehicle=vehicle(), preview=preview, **JACOBI)
    np.testing.assert_array_equal(compensated.x, undelayed.x)
    np.testing.assert_array_equal(compensated.mu, undelayed.mu)
    # The lag is not negligible uncompensated (the C-PD's pitch loop suffers most).
    assert np.all(deviation(delayed, undelayed)[:3] > [0.01, 0.01, 0.1])
    # Other lags: a pure one-step computation delay (Gauss-Seidel, L = 1), and an estimate
    # two steps late (L = 3).
    gs = loop.run(make(1), STATION, n, vehicle=vehicle(), preview=preview)
    np.testing.assert_array_equal(gs.x, undelayed.x)
    late = loop.run(make(3), STATION, n, vehicle=vehicle(), preview=preview, exchange="jacobi",
                    estimate_delay=2)
    np.testing.assert_array_equal(late.x, undelayed.x)


def test_a_lag_that_is_not_there_is_not_compensated_for_free():
    """lag_steps = 2 in a Gauss-Seidel loop over-predicts by one step: not the undelayed loop."""
    n = 200
    undelayed = loop.run(cpd(0), STATION, n, vehicle=vehicle())
    wrong = loop.run(cpd(2), STATION, n, vehicle=vehicle())
    assert deviation(wrong, undelayed)[:3].max() > 1e-3


def test_compensated_cpd_at_corners_is_close_to_the_undelayed_loop():
    """The square's corners break the C-PD's one-step extrapolation of the reference: the
    compensated loop is exact up to the first corner (the mission's start at 2 s) and then
    stays within a few mm, against centimetres and 20 deg uncompensated."""
    n = 240
    undelayed = loop.run(cpd(0), SQUARE, n, vehicle=vehicle())
    delayed = loop.run(cpd(0), SQUARE, n, vehicle=vehicle(), **JACOBI)
    compensated = loop.run(cpd(2), SQUARE, n, vehicle=vehicle(), **JACOBI)
    np.testing.assert_array_equal(compensated.x[:22], undelayed.x[:22])
    d_comp, d_del = deviation(compensated, undelayed), deviation(delayed, undelayed)
    assert np.all(d_comp[:3] < 0.1 * d_del[:3]), (d_comp, d_del)
    assert np.all(d_comp[:2] < 0.01) and d_comp[2] < np.radians(0.5)


@pytest.mark.slow
def test_compensated_nmpc_is_the_undelayed_nmpc_exactly_on_the_square():
    n = 120
    undelayed = loop.run(NMPC(timing=False, params=NEUTRAL, **RETUNED), SQUARE, n, vehicle=vehicle())
    compensated = loop.run(NMPC(timing=False, params=NEUTRAL, lag_steps=2, **RETUNED), SQUARE, n,
                           vehicle=vehicle(), **JACOBI)
    np.testing.assert_array_equal(compensated.x, undelayed.x)
    np.testing.assert_array_equal(compensated.mu, undelayed.mu)
    np.testing.assert_array_equal(compensated.outputs["eta_end"], undelayed.outputs["eta_end"])
    assert np.all(compensated.outputs["stats"][:, 3] == 0)      # no fallback
    delayed = loop.run(NMPC(timing=False, params=NEUTRAL, **RETUNED), SQUARE, n, vehicle=vehicle(),
                       **JACOBI)
    assert deviation(delayed, undelayed)[:2].max() > 0.05


# ---------------------------------------------------------------------------- the pieces
def test_unknown_load_is_the_load_that_explains_the_step():
    """A constant load the model does not know: the estimate recovers it to 5 % (one Newton step on
    the step's sensitivity to the load); a step the model explains gives exactly zero."""
    lag = LagPredictor(2, 0.1, TABLE_II)
    step = numeric_transition(TABLE_II, 10)
    x0 = np.array([50.0, 8.0, 0.05, 0.1, -0.05, 0.02])
    mu = np.array([0.2, -0.1, 0.05])
    load = np.array([20.0, -30.0, 1.0])
    lag.push(mu, np.zeros(3))
    lag.push(np.zeros(3), np.zeros(3))
    lag.push(np.zeros(3), np.zeros(3))
    lag.mu[0], lag.x_prev = mu, x0           # the step from x0 was made with mu
    (x1,) = step(x0, tau_max() * mu, load, 0.1)
    np.testing.assert_allclose(lag.unknown_load(x1), load, rtol=0.05)   # quadratic drag: one Newton step
    (x_known,) = step(x0, tau_max() * mu, np.zeros(3), 0.1)
    np.testing.assert_array_equal(lag.unknown_load(x_known), np.zeros(3))


@pytest.mark.parametrize("name", ["cpd", "ff", "nmpc"])
def test_state_round_trip_continues_bit_identically(name):
    sea = WaveField(sea_state="W1", wave_seed=2)
    noisy = Vehicle(x0=(50.0, 8.0, 0.0, 0.0, 0.0, 0.0), noise_seed=4)

    def make():
        if name == "cpd":
            return CascadedPD(lag_steps=2)
        if name == "ff":
            return FeedForward(lag_steps=2)
        return NMPC(timing=False, lag_steps=2, **RETUNED)

    rows = {"cpd": None, "ff": 1, "nmpc": 51}[name]
    preview = None if rows is None else loop.wave_preview(sea, rows)
    a = make()
    first = loop.run(a, SQUARE, 30, disturbance=loop.wave_disturbance(sea), preview=preview,
                     vehicle=noisy, **JACOBI)
    state = json.loads(json.dumps(a.get_state()))
    assert "lag" in state
    b = make()
    b.set_state(state)
    inputs = {"x_hat": first.x[-1], "x_ref": SQUARE.reference(3.0),
              "x_ref_horizon": SQUARE.horizon(3.0).ravel()}
    if preview is not None:
        inputs["tau_pred"] = np.ravel(preview(3.0, first.x[-1]))
        inputs["preview_valid"] = np.array([1.0])
    for c in (a, b):
        c.advance(3.0, 0.1, inputs)
    for key in a.output(3.1, inputs):
        np.testing.assert_array_equal(a.output(3.1, inputs)[key], b.output(3.1, inputs)[key])
    with pytest.raises(ValueError, match="lag"):
        make().set_state({k: v for k, v in state.items() if k != "lag"})


@pytest.mark.parametrize("bad", [-1, 1.5, True, "2"])
def test_lag_steps_must_be_a_non_negative_integer(bad):
    with pytest.raises(ValueError, match="lag_steps"):
        CascadedPD(lag_steps=bad)


def test_nmpc_needs_one_reference_row_more_with_the_option():
    with pytest.raises(ValueError, match="lag_steps"):
        NMPC(N=50, max_horizon=50, lag_steps=2)


def test_the_fmus_declare_lag_steps_off_by_default():
    from components.control.cpd_fmu import CPD
    from components.control.ff_fmu import FF
    from components.control.nmpc_fmu import NMPC as NMPCSlave

    for cls in (CPD, FF, NMPCSlave):
        assert cls.parameter_values()["lag_steps"] == 0
    assert CPD.make_model({"lag_steps": 2}).lag_steps == 2
    assert FF.make_model({"lag_steps": 2}).lag_steps == 2
