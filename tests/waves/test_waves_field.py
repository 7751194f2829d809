"""WaveField: the true sea as a Component (ports, purity, seeding, validation)."""
import json
import math

import numpy as np
import pytest

from components.component import Component
from components.parameters import TABLE_II
from components.waves.field import SEA_STATES, WaveField
from components.waves.loads import wave_loads
from components.waves.spectrum import buoy_spectrum, m0

ETA = np.array([50.0, 8.0, 0.05])
NU = np.array([0.2, -0.1, 0.02])
INPUTS = {"eta": ETA, "nu": NU}


def test_ports_contract_and_values():
    field = WaveField(sea_state="W2", wave_seed=4, buoy_x=0.0)
    assert isinstance(field, Component)
    t = 301.7
    out = field.output(t, INPUTS)
    assert list(out) == ["zeta_buoy", "tau_E", "zeta_vehicle", "v_p"]
    shapes = {name: v.shape for name, v in out.items()}
    assert shapes == {"zeta_buoy": (1,), "tau_E": (3,), "zeta_vehicle": (1,), "v_p": (2,)}
    assert all(v.dtype == float for v in out.values())
    waves = field.waves
    assert out["zeta_buoy"][0] == pytest.approx(float(waves.elevation(0.0, t)), abs=1e-14)
    assert out["zeta_vehicle"][0] == pytest.approx(float(waves.elevation(ETA[0], t)), abs=1e-14)
    u, w = waves.velocity(ETA[0], -ETA[1], t)          # wave frame: z = -depth
    np.testing.assert_allclose(out["v_p"], [u, w], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(out["tau_E"], wave_loads(waves, *ETA, t), rtol=1e-12, atol=1e-12)


def test_buoy_position_moves_the_measurement():
    a = WaveField(sea_state="W1", wave_seed=2, buoy_x=0.0)
    b = WaveField(sea_state="W1", wave_seed=2, buoy_x=50.0)
    t = 12.3
    # the buoy placed at the vehicle's x measures the vehicle's elevation
    assert b.output(t, INPUTS)["zeta_buoy"][0] == pytest.approx(
        a.output(t, INPUTS)["zeta_vehicle"][0], abs=1e-14)


def test_pure_function_of_time_no_hidden_state():
    field = WaveField(sea_state="W3", wave_seed=9)
    first = field.output(10.0, INPUTS)
    again = field.output(10.0, INPUTS)
    field.advance(10.0, 0.1, INPUTS)
    after = field.output(10.0, INPUTS)
    for name in first:
        np.testing.assert_array_equal(first[name], again[name])
        np.testing.assert_array_equal(first[name], after[name])
    state = field.get_state()
    assert state == {} and json.loads(json.dumps(state)) == {}
    field.set_state(state)
    with pytest.raises(ValueError):
        field.set_state({"t": 1.0})


def test_same_seed_same_sea_other_seed_other_sea():
    a = WaveField(sea_state="W1", wave_seed=5)
    b = WaveField(sea_state="W1", wave_seed=5)
    c = WaveField(sea_state="W1", wave_seed=6)
    t = np.arange(0.0, 60.0, 0.1)
    np.testing.assert_array_equal(a.waves.elevation(0.0, t), b.waves.elevation(0.0, t))
    assert not np.allclose(a.waves.elevation(0.0, t), c.waves.elevation(0.0, t))
    assert a.waves.n_components == 27


def test_resampled_and_linear_options():
    field = WaveField(sea_state="W2", wave_seed=1, n_components=64, second_order=False)
    assert field.waves.n_components == 64 and not field.waves.second_order
    f, S = buoy_spectrum("W2")
    assert np.sum(field.waves.amplitude**2) / 2 == pytest.approx(m0(f, S), rel=0.03)


def test_relative_velocity_uses_nu():
    base = WaveField(sea_state="W1", wave_seed=3)
    rel = WaveField(sea_state="W1", wave_seed=3, relative_velocity=True)
    t = 55.0
    at_rest = {"eta": ETA, "nu": np.zeros(3)}
    np.testing.assert_allclose(rel.output(t, at_rest)["tau_E"], base.output(t, at_rest)["tau_E"],
                               rtol=1e-12, atol=1e-12)
    assert not np.allclose(rel.output(t, INPUTS)["tau_E"], base.output(t, INPUTS)["tau_E"])
    with pytest.raises(ValueError, match="nu"):
        rel.output(t, {"eta": ETA})


def test_jonswap_sea_has_its_significant_height():
    field = WaveField(sea_state="JONSWAP", Hs=2.0, Tp=8.0, gamma=3.3, wave_seed=0)
    t = np.arange(0.0, 3 * 3600.0, 0.5)
    assert 4 * np.std(field.waves.elevation(0.0, t)) == pytest.approx(2.0, rel=0.03)


def test_paper_scenario_load_magnitudes_are_plausible():
    """W1 at the paper's start point (x = 50 m, 8 m deep): loads of tens of newtons,
    tenths of a newton-metre, i.e. comparable with the 35 N thrusters, not orders off."""
    field = WaveField(sea_state="W1", wave_seed=0)
    t = np.arange(300.0, 600.0, 1.0)
    tau = np.array([field.output(tk, {"eta": np.array([50.0, 8.0, 0.0])})["tau_E"] for tk in t])
    rms = np.sqrt(np.mean(tau**2, axis=0))
    assert 1.0 < rms[0] < 100.0 and 1.0 < rms[1] < 100.0
    assert 1e-3 < rms[2] < 5.0


@pytest.mark.parametrize("kwargs, match", [
    (dict(water_depth=0.0), "water_depth"), (dict(water_depth=-54.0), "water_depth"),
    (dict(sea_state="W9"), r"'W9'.*W1.*W2.*W3.*JONSWAP"),
    (dict(sea_state="JONSWAP", Tp=8.0), "Hs"),
    (dict(sea_state="JONSWAP", Hs=0.0, Tp=8.0), "Hs"),
    (dict(sea_state="JONSWAP", Hs=2.0, Tp=-1.0), "Tp"),
    (dict(wave_seed=-1), "wave_seed"), (dict(wave_seed=1.5), "wave_seed"),
    (dict(n_components=1), "n_components"), (dict(n_components=-3), "n_components"),
    (dict(n_strips=0), "n_strips"), (dict(buoy_x=np.nan), "buoy_x"),
    (dict(second_order="no"), "second_order"), (dict(params=None), "params"),
])
def test_bad_parameters_raise_naming_them(kwargs, match):
    with pytest.raises(ValueError, match=match):
        WaveField(**kwargs)


@pytest.mark.parametrize("inputs, match", [
    ({"eta": [50.0, np.nan, 0.0], "nu": NU}, r"eta must be finite.*nan"),
    ({"eta": ETA, "nu": [0.0, np.inf, 0.0]}, r"nu must be finite.*inf"),
    ({"eta": [50.0, 8.0], "nu": NU}, "eta must have shape"),
    ({"nu": NU}, "'eta'"),
    ({"eta": [50.0, 60.0, 0.0]}, "below the seabed"),
])
def test_bad_inputs_raise_naming_port_and_value(inputs, match):
    field = WaveField(sea_state="W1")
    with pytest.raises(ValueError, match=match):
        field.output(0.0, inputs)
    with pytest.raises(ValueError, match=match):
        field.advance(0.0, 0.1, inputs)


def test_above_the_surface_the_output_has_no_load_and_the_step_is_refused():
    """A breach: the point can be recorded (no wave load out of the water, the elevations as
    anywhere), the step from it cannot (the load model ends at the surface)."""
    field = WaveField(sea_state="W1")
    out = field.output(3.0, {"eta": [50.0, -1.0, 0.0], "nu": NU})
    assert np.array_equal(out["tau_E"], np.zeros(3))
    below = field.output(3.0, {"eta": [50.0, 1.0, 0.0], "nu": NU})
    assert out["zeta_buoy"] == below["zeta_buoy"] and out["zeta_vehicle"] == below["zeta_vehicle"]
    with pytest.raises(ValueError, match="above the still-water surface"):
        field.advance(3.0, 0.1, {"eta": [50.0, -1.0, 0.0]})


def test_bad_time_raises():
    field = WaveField()
    with pytest.raises(ValueError, match="t must be finite"):
        field.output(math.nan, INPUTS)
    with pytest.raises(ValueError, match="h must be > 0"):
        field.advance(0.0, 0.0, INPUTS)


def test_sea_states_listed():
    assert SEA_STATES == ("W1", "W2", "W3", "JONSWAP", "spectrum", "record")
    assert WaveField(params=TABLE_II.with_(length=0.3)).params.length == 0.3
