"""NMPC in closed loop with the vehicle model (``components.control.nmpc_loop``): tracking
against the C-PD in still water, rejection of a known constant load given as preview, input
bounds in saturating loads and waves, and fallbacks that keep the run going."""
import numpy as np
import pytest

from components.control import nmpc_loop as loop
from components.control import nmpc_ocp
from components.control.cpd import PREVIOUS_GAINS, CascadedPD
from components.control.nmpc import NMPC
from components.reference.square import SquareMission
from components.vehicle.dynamics import restoring
from components.vehicle.thrusters import tau_max
from components.waves.field import WaveField

X0 = np.array([50.0, 8.0, 0.0, 0.0, 0.0, 0.0])
# A 1 m square flown in 20 s (0.2 m/s, three times the paper's speed), starting at 2 s.
SHORT = dict(start_x=50.0, start_depth=8.0, side=1.0, mission_start=2.0, mission_duration=20.0,
             horizon=50)
RETUNED = dict(Q=(250.0, 250.0, 5.0e4), P=(250.0, 250.0, 5.0e4))


def station(seconds):
    """Station keeping at X0 (the mission starts after the run)."""
    return SquareMission(mission_start=seconds + 10.0, horizon=50)


@pytest.mark.parametrize("solver", ["ipopt", "sqpmethod", "rti"])
def test_tracks_the_square_better_than_cpd_in_still_water(solver):
    mission = SquareMission(**SHORT)
    n = 240
    nmpc = loop.run(NMPC(solver=solver, timing=False), mission, n)
    cpd = loop.run(CascadedPD(), mission, n)
    r_nmpc, r_cpd = nmpc.rmse(2.0), cpd.rmse(2.0)
    # The C-PD lags the moving reference by ~v / Kp; the NMPC sees the corners coming.
    assert np.all(r_nmpc[:2] < 0.25 * r_cpd[:2]), (r_nmpc, r_cpd)
    assert r_nmpc[2] < np.radians(0.5)
    assert np.all(nmpc.outputs["stats"][:, 3] == 0)          # no fallback


def test_known_constant_load_is_rejected_with_preview():
    """A constant load [30 N, -40 N, 2 N m] (30 %, 29 %, 12 % of the thrust capacity) on a
    station-keeping vehicle. With the load as preview the model is exact: the controller
    thrusts against it from the first step and holds the pose (steady error ~0). Without,
    the model expects no load: the steady error is what the cost needs to ask for the thrust
    that balances it."""
    load = np.array([30.0, -40.0, 2.0])
    n = 150
    kwargs = dict(mission=station(15.0), n_steps=n, disturbance=loop.constant(load))
    blind = loop.run(NMPC(timing=False, **RETUNED), **kwargs)
    seen = loop.run(NMPC(timing=False, **RETUNED), preview=loop.constant_preview(load, 51), **kwargs)
    steady = slice(100, None)
    e_blind = np.abs(blind.error()[steady]).mean(axis=0)
    e_seen = np.abs(seen.error()[steady]).mean(axis=0)
    assert np.all(e_blind > [0.005, 0.005, 1e-4]), e_blind
    assert np.all(e_seen < 0.05 * e_blind), (e_seen, e_blind)
    # The steady control balances the load and the net buoyancy in both cases:
    # B_mu mu + tau_E - g(eta) = 0 (eq. `dynamic_equation` at rest).
    for res in (seen, blind):
        balance = (restoring(res.x[steady, :3].mean(axis=0)) - load) / tau_max()
        np.testing.assert_allclose(res.mu[steady].mean(axis=0), balance, atol=1e-3)
    assert np.all(seen.outputs["preview_used"] == 1.0) and np.all(blind.outputs["preview_used"] == 0.0)


@pytest.mark.parametrize("solver", ["ipopt", "sqpmethod"])
def test_input_bounds_hold_at_every_step_beyond_the_thrust_capacity(solver):
    """Surge and heave loads 1.5 times the thrust capacity (previewed): the vehicle is
    swept away, mu pushes back at its bounds and never beyond them."""
    load = np.array([1.5, -1.5, 0.0]) * tau_max()
    res = loop.run(NMPC(timing=False, solver=solver, **RETUNED), station(3.0), 30,
                   disturbance=loop.constant(load), preview=loop.constant_preview(load, 51))
    assert np.all(np.abs(res.mu) <= 1.0)
    np.testing.assert_allclose(res.mu[1:, :2], [[-1.0, 1.0]] * 30, atol=1e-6)
    assert np.all(np.isfinite(res.x)) and np.abs(res.x[:, 2]).max() < np.radians(2.0)


@pytest.mark.parametrize("solver", ["ipopt", "sqpmethod", "rti"])
def test_input_bounds_hold_in_steep_waves_near_the_surface(solver):
    """W1 (the steepest sea) on the top leg of the paper's square, 3 m deep, with the
    field's own load as preview: |mu| <= 1 at every step, pitch held; IPOPT solves every
    step, the SQP method nearly every one (its Gauss-Newton iterations converge slowly when
    the waves overpower the thrusters) and every miss is a counted fallback."""
    field = WaveField(sea_state="W1", wave_seed=1)
    mission = SquareMission(horizon=50)
    t0 = 452.0                                          # top leg, depth 3 m
    x0 = np.concatenate([mission.reference(t0), np.zeros(3)])
    res = loop.run(NMPC(solver=solver, timing=False, **RETUNED), mission, 60, t0=t0, x0=x0,
                   disturbance=loop.wave_disturbance(field), preview=loop.wave_preview(field, 51))
    assert np.all(np.abs(res.mu) <= 1.0)
    assert np.abs(res.mu).max() > 0.99                 # the waves do saturate the thrusters
    assert np.abs(res.x[:, 2]).max() < np.radians(5.0)
    stats = res.outputs["stats"]
    failed = stats[:, 2] != nmpc_ocp.SOLVED
    assert failed.sum() <= (0 if solver == "ipopt" else 3)
    np.testing.assert_array_equal(stats[:, 3] != 0, failed)
    np.testing.assert_array_equal(stats[:, 4], np.cumsum(failed))


def test_run_with_every_solve_failing_is_the_cpd_run():
    """An iteration cap of zero: every solve fails, no plan ever exists, so every step
    falls back to the C-PD: the closed loop is the C-PD's, bit for bit, and counted."""
    mission = SquareMission(**SHORT)
    n = 60
    failing = loop.run(NMPC(max_iter=0, timing=False), mission, n)
    cpd = loop.run(CascadedPD(**PREVIOUS_GAINS), mission, n)     # the NMPC's fallback gains
    np.testing.assert_array_equal(failing.x, cpd.x)
    np.testing.assert_array_equal(failing.mu, cpd.mu)
    stats = failing.outputs["stats"]
    assert np.all(stats[:, 2] == nmpc_ocp.ITERATION_LIMIT) and np.all(stats[:, 3] == 2)
    np.testing.assert_array_equal(stats[:, 4], np.arange(1, n + 2))


def test_unreachable_hard_terminal_set_falls_back_and_recovers():
    """The reference jumps 2 m ahead; a hard terminal disc of 5 cm cannot be reached in
    2 s at first: those solves fail and the fallback drives the vehicle; once the disc is
    reachable the NMPC solves again and holds the new point."""
    mission = SquareMission(start_x=52.0, start_depth=8.0, mission_start=100.0, horizon=50)
    res = loop.run(NMPC(terminal="hard", terminal_radius=0.05, timing=False, **RETUNED), mission, 100)
    stats = res.outputs["stats"]
    assert stats[0, 2] != nmpc_ocp.SOLVED and stats[0, 3] == 2
    first_solved = int(np.argmax(stats[:, 2] == nmpc_ocp.SOLVED))
    assert first_solved > 0 and np.all(stats[first_solved + 5:, 2] == nmpc_ocp.SOLVED)
    assert stats[-1, 4] >= first_solved                  # every failed step counted
    assert np.all(np.abs(res.error()[-10:, :2]) < 0.01)
