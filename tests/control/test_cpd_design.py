"""The designed C-PD gains (components.control.cpd, "designed"): margins of the sampled loop
checked against an independent transfer-function computation (scipy.signal), the closed-loop
poles against the characteristic polynomial and a simulation of the linearised loop, the
calm-water step response of the nonlinear vehicle against the linear design, and the named
previous set reproducing the previous defaults exactly."""
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.signal import cont2discrete

from components.control import CascadedPD
from components.control.cpd import (GAIN_SETS, KD_DEFAULT, KP_DEFAULT, KV_DEFAULT, PREVIOUS_GAINS,
                                    gain_set, resolve_gains)
from components.control.stability import (DESIGN_RULE, DOFS, closed_loop_matrix, coupled_poles,
                                          dof_plants, dof_poles, gain_margin, loop_margins,
                                          loop_response, meets_rule, spectral_radius, zoh)
from components.parameters import TABLE_II
from components.vehicle.model import Vehicle

DT = 0.1
ROOT = Path(__file__).resolve().parents[2]
DESIGNED = dict(Kp=KP_DEFAULT, Kd=KD_DEFAULT, Kv=KV_DEFAULT)


@pytest.fixture(scope="module")
def plants():
    return dof_plants(TABLE_II)


def gains_of(gains, i):
    return [gains[k][i] for k in ("Kp", "Kd", "Kv")]


def scipy_loop(plant, Kp, Kd, Kv, dt=DT, c=1.0):
    """L(z) as numerator/denominator polynomials in z, from scipy's ZOH of the transfer
    function tau_max / (I s^2 + D s + K) (position) and s times it (velocity)."""
    den_s = [plant.inertia, plant.damping, plant.stiffness]
    num_x, den_x, _ = cont2discrete(([plant.tau_max], den_s), dt, method="zoh")
    num_v, den_v, _ = cont2discrete(([plant.tau_max, 0.0], den_s), dt, method="zoh")
    num_x, num_v = np.atleast_2d(num_x)[0], np.atleast_2d(num_v)[0]
    np.testing.assert_allclose(den_x, den_v)
    # (Kp + c Kd (1 - z^-1)) = ((Kp + c Kd) z - c Kd) / z
    pd = np.array([Kp + c * Kd, -c * Kd])
    num = Kv * (np.polymul(pd, num_x) + np.polymul([1.0, 0.0], num_v))
    den = np.polymul([1.0, 0.0], den_x)
    return num, den


@pytest.mark.parametrize("dof", DOFS)
def test_loop_response_matches_scipys_transfer_function(plants, dof):
    plant = plants[dof]
    g = gains_of(DESIGNED, DOFS.index(dof))
    num, den = scipy_loop(plant, *g)
    w = np.linspace(0.05, np.pi / DT * 0.99, 50)
    z = np.exp(1j * w * DT)
    np.testing.assert_allclose(loop_response(plant, *g, w), np.polyval(num, z) / np.polyval(den, z),
                               rtol=1e-9)


@pytest.mark.parametrize("dof", DOFS)
def test_designed_gains_meet_the_rule_by_an_independent_computation(plants, dof):
    plant = plants[dof]
    g = gains_of(DESIGNED, DOFS.index(dof))
    m = loop_margins(plant, *g)
    assert meets_rule(m)
    num, den = scipy_loop(plant, *g)
    L = lambda w: np.polyval(num, np.exp(1j * w * DT)) / np.polyval(den, np.exp(1j * w * DT))
    # Phase margin at the crossover found by root finding on |L| - 1.
    wc = brentq(lambda w: abs(L(w)) - 1.0, 1.0, np.pi / DT * 0.999)
    pm = 180.0 + np.degrees(np.angle(L(wc)))
    assert m.crossover == pytest.approx(wc, rel=1e-3)
    assert m.phase_margin == pytest.approx(pm, abs=0.05)
    assert pm >= DESIGN_RULE["phase_margin"] and np.radians(pm) / wc >= DESIGN_RULE["delay_margin"]
    # Gain margin: the frequency-domain crossing against the pole-based bisection.
    assert m.gain_margin == pytest.approx(gain_margin(plant, *g), rel=1e-6)
    assert m.gain_margin >= DESIGN_RULE["gain_margin"]
    # Closed-loop poles: the roots of den + num (1 + L = 0) against the state-space eigenvalues.
    roots = np.roots(np.polyadd(den, num))
    poles = dof_poles(plant, *g)
    np.testing.assert_allclose(np.sort(np.abs(roots))[::-1], np.abs(poles)[:roots.size], atol=1e-9)
    assert spectral_radius(roots) == pytest.approx(m.radius, rel=1e-9)
    assert m.radius <= DESIGN_RULE["radius"]


def test_designed_gains_use_more_of_the_pitch_authority_than_the_previous(plants):
    pitch = plants["pitch"]
    new = loop_margins(pitch, *gains_of(DESIGNED, 2))
    old = loop_margins(pitch, *gains_of(PREVIOUS_GAINS, 2))
    assert new.stiffness > 2.0 * old.stiffness and new.damping > 1.3 * old.damping
    # The previous pitch loop had spare margin (GM 4.5): the design spends it.
    assert old.gain_margin > new.gain_margin >= DESIGN_RULE["gain_margin"]


def test_coupled_loop_is_stable_and_close_to_the_per_dof_design():
    radius = spectral_radius(coupled_poles(**DESIGNED))
    per_dof = max(spectral_radius(p) for p in CascadedPD().poles().values())
    assert radius < DESIGN_RULE["radius"]
    assert radius == pytest.approx(per_dof, abs=0.15)


def test_impulse_response_of_the_linearised_loop_matches_the_pole_analysis(plants):
    """The real CascadedPD on the linearised pitch DoF integrated by scipy, against the powers
    of the closed-loop matrix whose eigenvalues are the poles."""
    plant = plants["pitch"]
    i = DOFS.index("pitch")
    ref = np.array([50.0, 8.0, 0.0])
    c = CascadedPD(**DESIGNED)
    s = np.array([0.0, 1e-2])                  # an impulse: a pitch-rate kick, 0.01 rad/s
    A, B = plant.continuous()
    M = closed_loop_matrix(A, B, np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]),
                           *gains_of(DESIGNED, i), DT, "difference")
    lin = np.r_[s, 0.0]                        # (s, e_{k-1}); e_{-1} = e_0 (no derivative kick)
    lin[2] = -s[0]
    for k in range(40):
        x_hat = np.r_[ref, 0.0, 0.0, 0.0]
        x_hat[i], x_hat[3 + i] = s[0], s[1]
        inputs = {"x_hat": x_hat, "x_ref": ref}
        mu = c.output(k * DT, inputs)["mu"][i]
        c.advance(k * DT, DT, inputs)
        rhs = lambda t, y: [y[1], (plant.tau_max * mu - plant.damping * y[1]
                                   - plant.stiffness * y[0]) / plant.inertia]
        s = solve_ivp(rhs, (0.0, DT), s, rtol=1e-12, atol=1e-15).y[:, -1]
        lin = M @ lin
        np.testing.assert_allclose(s, lin[:2], rtol=0, atol=1e-9)
    assert np.max(np.abs(s)) < 1e-2 * spectral_radius(np.linalg.eigvals(M)) ** 30


def step_response(gains, dof, size, seconds=6.0):
    """Calm water, perfect state: the nonlinear vehicle and the real C-PD after a step of
    ``size`` in the reference of ``dof``; returns the error of that DoF at every step."""
    i = DOFS.index(dof)
    ref0 = np.array([50.0, 8.0, 0.0])
    v = Vehicle(x0=np.r_[ref0, 0.0, 0.0, 0.0], sigma=np.zeros(6))
    c = CascadedPD(**gains)
    # Start at the PD's equilibrium against the net buoyancy (a steady depth offset).
    for k in range(300):
        inputs = {"x_hat": v.state, "x_ref": ref0}
        mu = c.output(0.0, inputs)["mu"]
        c.advance(0.0, DT, inputs)
        v.advance(0.0, DT, {"mu": mu, "tau_E": np.zeros(3)})
    offset = v.state[:3] - ref0
    ref = ref0.copy()
    ref[i] += size
    err, mus = [], []
    for k in range(int(round(seconds / DT))):
        inputs = {"x_hat": v.state, "x_ref": ref}
        mu = c.output(k * DT, inputs)["mu"]
        c.advance(k * DT, DT, inputs)
        err.append(ref[i] - (v.state[i] - offset[i]))
        mus.append(mu[i])
        v.advance(k * DT, DT, {"mu": mu, "tau_E": np.zeros(3)})
    return np.array(err), np.array(mus)


def linear_step(plant, g, size, steps):
    """The same step through the design's model: the per-DoF ZOH plant (restoring stiffness
    about zero, so a pitch step keeps the offset K / (K + K_v K_p tau_max) of a PD) and the
    law of eq. `PIDcontrol`."""
    Kp, Kd, Kv = g
    Ad, Bd = zoh(*plant.continuous(), DT)
    s, e_prev, out = np.zeros(2), 0.0, []      # e before the step: 0 (the derivative kicks)
    for _ in range(steps):
        e = size - s[0]
        out.append(e)
        mu = Kv * (Kp * e + Kd * (e - e_prev) - s[1])
        e_prev = e
        s = Ad @ s + Bd[:, 0] * mu
    return np.array(out)


def settling_step(err, size, band=0.02):
    """The first step after which the error stays within ``band`` of the step of its final value."""
    outside = np.nonzero(np.abs(err - err[-1]) > band * abs(size))[0]
    return int(outside[-1]) + 1 if outside.size else 0


@pytest.mark.parametrize("dof, size", [("surge", 0.01), ("heave", 0.01), ("pitch", 0.01)])
def test_calm_water_step_response_settles_as_designed(plants, dof, size):
    i = DOFS.index(dof)
    err, mus = step_response(DESIGNED, dof, size)
    assert np.max(np.abs(mus)) < 1.0                       # small step: no saturation
    lin = linear_step(plants[dof], gains_of(DESIGNED, i), size, err.size)
    # The nonlinear vehicle (coupling, quadratic drag, rotation of the error) follows the
    # per-DoF linear design to a few per cent of the step ...
    assert np.max(np.abs(err - lin)) < 0.05 * size
    # ... and settles into 2 % of the step when the design says (within two steps), in
    # about a second: the slowest pole's decay.
    k_lin, k_sim = settling_step(lin, size), settling_step(err, size)
    assert abs(k_sim - k_lin) <= 2
    radius = loop_margins(plants[dof], *gains_of(DESIGNED, i)).radius
    assert k_lin <= np.log(0.02) / np.log(radius) + 6
    assert abs(err[-1] - lin[-1]) < 0.02 * size             # the same steady offset
    assert k_sim * DT < 1.5


def test_named_sets_and_their_errors():
    assert gain_set("previous") == {k: tuple(v) for k, v in PREVIOUS_GAINS.items()}
    assert resolve_gains("custom", KP_DEFAULT, KD_DEFAULT, KV_DEFAULT)["Kp"] == KP_DEFAULT
    assert resolve_gains("previous", KP_DEFAULT, KD_DEFAULT, KV_DEFAULT) == gain_set("previous")
    with pytest.raises(ValueError, match="gains must be one of"):
        gain_set("soft")
    with pytest.raises(ValueError, match="Kv must be left at its default"):
        resolve_gains("previous", KP_DEFAULT, KD_DEFAULT, (1.0, 1.0, 1.0))
    assert set(GAIN_SETS) == {"designed", "previous", "authors"}


def short_cpd_w1(tmp_path, parameters=""):
    """scenarios/cpd_W1.toml, 40 s with a 10 s warm-up, with ``parameters`` on the controller."""
    from orchestrator import scenario as sc
    text = (ROOT / "scenarios" / "cpd_W1.toml").read_text()
    text = text.replace("stop = 600.0", "stop = 40.0").replace("warmup = 300.0", "warmup = 10.0")
    if parameters:
        text = text.replace('fmu = "CPD"', f'fmu = "CPD"\nparameters = {{ {parameters} }}')
    path = tmp_path / f"cpd_W1_{abs(hash(parameters))}.toml"
    path.write_text(text)
    return sc.load(path)


def test_previous_set_reproduces_the_previous_defaults_exactly(tmp_path):
    """gains = "previous" runs the loop bit for bit as the explicit previous values (the
    defaults before the design), and differs from the designed default."""
    from orchestrator.inprocess import run_inprocess
    explicit = ", ".join(f'"{k}.{dof}" = {v[i]!r}' for k, v in PREVIOUS_GAINS.items()
                         for i, dof in enumerate(DOFS))
    named = run_inprocess(short_cpd_w1(tmp_path, 'gains = "previous"'))
    given = run_inprocess(short_cpd_w1(tmp_path, explicit))
    default = run_inprocess(short_cpd_w1(tmp_path))
    for name in named.names:
        np.testing.assert_array_equal(named.column(name), given.column(name), err_msg=name)
    assert not np.array_equal(named.column("controller.mu.pitch"), default.column("controller.mu.pitch"))


def test_a_named_set_with_explicit_gains_is_refused(tmp_path):
    from orchestrator.inprocess import run_inprocess
    with pytest.raises(Exception, match="Kp must be left at its default"):
        run_inprocess(short_cpd_w1(tmp_path, 'gains = "previous", "Kp.pitch" = 3.0'))
