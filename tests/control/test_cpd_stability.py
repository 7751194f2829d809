"""Discrete-time stability analysis of the sampled C-PD loop, checked against simulations
(scipy integration of the linearised plant, the nonlinear vehicle model) and scipy's ZOH."""
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete

from components.control import CascadedPD
from components.control.cpd import AUTHORS_GAINS, KD_DEFAULT, KP_DEFAULT, KV_DEFAULT, PREVIOUS_GAINS
from components.control.stability import (DOFS, coupled_poles, cpd_poles, dof_plants,
                                          dof_poles, gain_margin, spectral_radius, zoh)
from components.parameters import GRAVITY, TABLE_II
from components.vehicle.model import Vehicle

DT = 0.1
REF = np.array([50.0, 8.0, 0.0])
# The analysis is checked on the previous default set (surge 2, 1, 1; heave 1.2, 3, 1.2;
# pitch 4, 2, 0.1: slow enough modes to measure decay rates well); the designed defaults
# are checked in test_cpd_design.py.
CHOSEN = dict(PREVIOUS_GAINS)


@pytest.fixture(scope="module")
def plants():
    return dof_plants(TABLE_II)


def test_zoh_matches_scipy():
    rng = np.random.default_rng(0)
    A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    Ad, Bd = zoh(A, B, 0.1)
    Ad_s, Bd_s, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 2))), 0.1, method="zoh")
    np.testing.assert_allclose(Ad, Ad_s, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Bd, Bd_s, rtol=1e-12, atol=1e-14)


def test_per_dof_plants_from_the_vehicle_match_table_ii(plants):
    p = TABLE_II
    m = p.W / GRAVITY
    surge, heave, pitch = plants["surge"], plants["heave"], plants["pitch"]
    np.testing.assert_allclose([surge.inertia, heave.inertia, pitch.inertia],
                               [m + p.X_udot, m + p.Z_wdot, p.I_y + p.M_qdot], rtol=1e-9)
    np.testing.assert_allclose([surge.damping, heave.damping, pitch.damping],
                               [p.X_u, p.Z_w, p.M_q], rtol=1e-5)
    np.testing.assert_allclose([surge.stiffness, heave.stiffness], [0.0, 0.0], atol=1e-6)
    assert pitch.stiffness == pytest.approx(p.z_B * p.B, rel=1e-6)   # righting moment z_B B
    assert surge.tau_max == pytest.approx(4 * p.T_max * np.cos(np.radians(p.alpha_deg)))
    assert heave.tau_max == pytest.approx(4 * p.T_max)


def simulate_dof(plant, dof, gains, derivative, s0, steps, delay=0):
    """Closed loop of the real CascadedPD with one DoF of the linearised plant, integrated
    by scipy over each step with mu held; returns the states [x, v] at every step."""
    i = DOFS.index(dof)
    c = CascadedPD(derivative=derivative, dt=DT, **gains)
    pending = [0.0] * delay
    s = np.array(s0, dtype=float)
    out = [s.copy()]
    for k in range(steps):
        x_hat = np.r_[REF, 0.0, 0.0, 0.0]
        x_hat[i] += s[0]
        x_hat[3 + i] = s[1]
        inputs = {"x_hat": x_hat, "x_ref": REF}
        mu = c.output(k * DT, inputs)["mu"][i]
        c.advance(k * DT, DT, inputs)
        pending.append(mu)
        applied = pending.pop(0)
        rhs = lambda t, y: [y[1], (plant.tau_max * applied - plant.damping * y[1]
                                   - plant.stiffness * y[0]) / plant.inertia]
        s = solve_ivp(rhs, (0.0, DT), s, rtol=1e-11, atol=1e-40).y[:, -1]
        out.append(s.copy())
    return np.array(out)


def decay_rate(states, k1, k2, width):
    """Per-step growth of the state norm between two windows (works for complex poles)."""
    n1 = np.linalg.norm(states[k1:k1 + width])
    n2 = np.linalg.norm(states[k2:k2 + width])
    return (n2 / n1) ** (1.0 / (k2 - k1))


@pytest.mark.parametrize("dof, derivative", [("surge", "difference"), ("surge", "rate"),
                                             ("heave", "difference"), ("pitch", "difference"),
                                             ("pitch", "rate")])
def test_poles_predict_the_decay_of_the_simulated_linear_loop(plants, dof, derivative):
    i = DOFS.index(dof)
    g = {k: v[i] for k, v in CHOSEN.items()}
    radius = spectral_radius(dof_poles(plants[dof], g["Kp"], g["Kd"], g["Kv"], DT, derivative))
    s = simulate_dof(plants[dof], dof, CHOSEN, derivative, [1e-3, 0.0], 120)
    measured = decay_rate(s, 20, 60, 40)
    assert measured == pytest.approx(radius, rel=0.02)


def test_one_step_delay_poles_match_a_delayed_simulation(plants):
    g = {k: v[0] for k, v in CHOSEN.items()}
    radius = spectral_radius(dof_poles(plants["surge"], g["Kp"], g["Kd"], g["Kv"], DT,
                                       "difference", delay=1))
    s = simulate_dof(plants["surge"], "surge", CHOSEN, "difference", [1e-3, 0.0], 120, delay=1)
    assert decay_rate(s, 20, 60, 40) == pytest.approx(radius, rel=0.02)
    assert radius > spectral_radius(dof_poles(plants["surge"], g["Kp"], g["Kd"], g["Kv"]))


def test_gain_margin_brackets_the_simulated_stability_boundary(plants):
    p = plants["surge"]
    g = {k: v[0] for k, v in CHOSEN.items()}
    gm = gain_margin(p, g["Kp"], g["Kd"], g["Kv"], DT, "difference")
    assert gm > 2.5
    for factor, grows in ((0.97, False), (1.03, True)):
        scaled = replace(p, tau_max=p.tau_max * gm * factor)
        s = simulate_dof(scaled, "surge", CHOSEN, "difference", [1e-9, 0.0], 120)
        assert (decay_rate(s, 40, 80, 40) > 1.0) == grows


def simulate_vehicle(gains, derivative, x0, steps, ref=REF):
    """The real C-PD on the real (nonlinear) vehicle model, perfect state, still water."""
    v = Vehicle(x0=x0, sigma=np.zeros(6))
    c = CascadedPD(derivative=derivative, dt=DT, **gains)
    states, mus = [v.state], []
    for k in range(steps):
        inputs = {"x_hat": v.state, "x_ref": ref}
        mu = c.output(k * DT, inputs)["mu"]
        c.advance(k * DT, DT, inputs)
        v.advance(k * DT, DT, {"mu": mu, "tau_E": np.zeros(3)})
        states.append(v.state)
        mus.append(mu)
    return np.array(states), np.array(mus)


@pytest.mark.parametrize("derivative", ["difference", "rate"])
def test_coupled_poles_predict_the_decay_of_the_nonlinear_vehicle(derivative):
    radius = spectral_radius(coupled_poles(derivative=derivative, **CHOSEN))
    assert radius < 1.0
    x0 = np.r_[REF + [2e-3, -1e-3, 1e-3], 0.0, 0.0, 0.0]
    states, _ = simulate_vehicle(CHOSEN, derivative, x0, 160)
    # Increments remove the constant equilibrium offset (net buoyancy against a PD).
    increments = np.diff(states, axis=0)
    assert decay_rate(increments, 40, 100, 40) == pytest.approx(radius, rel=0.02)


def test_authors_gains_are_unstable_by_the_poles():
    for derivative in ("difference", "rate"):
        poles = cpd_poles(derivative=derivative, **AUTHORS_GAINS)
        assert spectral_radius(poles["pitch"]) > 4.0
        assert spectral_radius(coupled_poles(derivative=derivative, **AUTHORS_GAINS)) > 1.0
    # Surge read as a rate: the authors' surge and heave with a stable pitch loop.
    mixed = dict(Kp=[1.2, 1.2, CHOSEN['Kp'][2]], Kd=[3.0, 3.0, CHOSEN['Kd'][2]],
                 Kv=[1.2, 1.2, CHOSEN['Kv'][2]])
    assert spectral_radius(coupled_poles(derivative="rate", **mixed)) > 1.0
    assert spectral_radius(coupled_poles(derivative="difference", **mixed)) < 1.0


@pytest.mark.parametrize("derivative", ["difference", "rate"])
def test_authors_gains_make_the_nonlinear_vehicle_oscillate_with_growing_pitch(derivative):
    x0 = np.r_[REF + [0.0, 0.0, 1e-4], 0.0, 0.0, 0.0]
    states, mus = simulate_vehicle(AUTHORS_GAINS, derivative, x0, 100)
    theta = states[:, 2]
    assert np.max(np.abs(theta[50:])) > 30 * np.max(np.abs(theta[:3]))    # grows ...
    sign_changes = np.count_nonzero(np.diff(np.sign(mus[50:, 2])))
    assert sign_changes > 40                                                # ... oscillating
    assert np.mean(np.abs(mus[50:, 2]) == 1.0) > 0.9                        # into saturation
    # The chosen gains from the same start settle.
    states, _ = simulate_vehicle(CHOSEN, derivative, x0, 100)
    assert np.max(np.abs(states[50:, 2])) < 1e-4


def test_authors_surge_read_as_rate_grows_in_the_nonlinear_vehicle():
    mixed = dict(Kp=[1.2, 1.2, CHOSEN['Kp'][2]], Kd=[3.0, 3.0, CHOSEN['Kd'][2]],
                 Kv=[1.2, 1.2, CHOSEN['Kv'][2]])
    x0 = np.r_[REF + [1e-4, 0.0, 0.0], 0.0, 0.0, 0.0]
    states, _ = simulate_vehicle(mixed, "rate", x0, 300)
    u = states[:, 3]
    assert np.max(np.abs(u[200:])) > 10 * np.max(np.abs(u[:50]))
    states, _ = simulate_vehicle(mixed, "difference", x0, 300)
    assert np.max(np.abs(states[200:, 3])) < 1e-2 * np.max(np.abs(states[:50, 3]))


def test_previous_gains_are_stable_with_margin(plants):
    for i, dof in enumerate(DOFS):
        g = [CHOSEN[k][i] for k in ("Kp", "Kd", "Kv")]
        assert spectral_radius(dof_poles(plants[dof], *g, DT, "difference")) < 0.95
        assert gain_margin(plants[dof], *g, DT, "difference") > 2.5
        assert gain_margin(plants[dof], *g, DT, "difference", delay=1) > 1.3
        assert spectral_radius(dof_poles(plants[dof], *g, DT, "rate")) < 1.0
    for kw in ({}, {"delay": 1}, {"derivative": "rate"}):
        assert spectral_radius(coupled_poles(**CHOSEN, **kw)) < 0.98
    poles = CascadedPD(**CHOSEN).poles()
    for dof in DOFS:
        np.testing.assert_array_equal(poles[dof], cpd_poles(**CHOSEN)[dof])


def test_analysis_rejects_bad_input():
    with pytest.raises(ValueError, match="Kp"):
        cpd_poles(Kp=[1.0, 1.0], Kd=KD_DEFAULT, Kv=KV_DEFAULT)
    with pytest.raises(ValueError, match="derivative"):
        cpd_poles(derivative="fast", **CHOSEN)
    with pytest.raises(ValueError, match="delay"):
        coupled_poles(delay=-1, **CHOSEN)
