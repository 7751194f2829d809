"""benchmarks/moment_budget.py: the pitch moment budget closes on the vehicle's equation of
motion, its Munk terms are the printed (Z_wdot - X_udot) u w form, and the relative-velocity
Munk moment vanishes for a vehicle moving with the water."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from components import frames
from components.parameters import TABLE_II
from components.vehicle import dynamics, thrusters
from components.waves.field import WaveField

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("moment_budget", ROOT / "benchmarks" / "moment_budget.py")
mb = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mb)


def series(sea, nu_of, n=30, seed=0):
    """Recorded-run columns at n instants: a random pose and control, the true wave load."""
    rng = np.random.default_rng(seed)
    t = 300.0 + 0.1 * np.arange(n)
    eta = np.c_[50.0 + rng.normal(0, 0.5, n), 4.0 + rng.normal(0, 0.3, n), rng.normal(0, 0.3, n)]
    nu = nu_of(eta, t, rng)
    mu = rng.uniform(-1.0, 1.0, (n, 3))
    tau_E = np.array([sea.output(ti, {"eta": e, "nu": v})["tau_E"] for ti, e, v in zip(t, eta, nu)])
    cols = {"time": t}
    for j, k in enumerate(("x", "depth", "theta")):
        cols[f"vehicle.eta.{k}"] = eta[:, j]
    for j, k in enumerate(("u", "w", "q")):
        cols[f"vehicle.nu.{k}"] = nu[:, j]
    for j, k in enumerate(("surge", "heave", "pitch")):
        cols[f"controller.mu.{k}"] = mu[:, j]
    for j, k in enumerate("XZM"):
        cols[f"waves.tau_E.{k}"] = tau_E[:, j]
    return cols


@pytest.fixture(scope="module")
def sea():
    return WaveField(sea_state="W1", wave_seed=1)


def test_budget_closes_on_the_equation_of_motion(sea):
    cols = series(sea, lambda eta, t, rng: rng.normal(0, 0.3, (t.size, 3)))
    b = mb.budget(cols, sea)
    p = TABLE_II
    for i in range(cols["time"].size):
        x = np.array([cols[f"vehicle.eta.{k}"][i] for k in ("x", "depth", "theta")]
                     + [cols[f"vehicle.nu.{k}"][i] for k in ("u", "w", "q")])
        mu = np.array([cols[f"controller.mu.{k}"][i] for k in ("surge", "heave", "pitch")])
        tau_E = np.array([cols[f"waves.tau_E.{k}"][i] for k in "XZM"])
        x_dot = dynamics.rhs(x, thrusters.mu_to_tau(mu, p), tau_E, p)
        u, w, q = x[3:]
        # The printed Munk form, from Table II directly.
        assert b["munk_abs"][i] == pytest.approx((p.Z_wdot - p.X_udot) * u * w, rel=1e-12, abs=1e-12)
        # The pitch row: (I_y + M_qdot) q_dot = the terms + the Coriolis part in q (-X_qdot q w).
        total = sum(b[k][i] for k in ("munk_abs", "coupling", "M_E", "restoring", "damping", "control"))
        total += p.X_qdot * q * w * -1.0
        assert (p.I_y + p.M_qdot) * x_dot[5] == pytest.approx(total, rel=1e-9, abs=1e-9)


def test_relative_munk_vanishes_moving_with_the_water(sea):
    def with_water(eta, t, rng):
        u_p, w_p = sea.waves.velocity(eta[:, 0], frames.depth_to_z(eta[:, 1]), t)
        u_b, w_b = frames.wave_velocity_to_body(u_p, w_p, eta[:, 2])
        return np.c_[u_b, w_b, rng.normal(0, 0.2, t.size)]

    b = mb.budget(series(sea, with_water), sea)
    assert np.max(np.abs(b["munk_rel"])) < 1e-12
    assert np.max(np.abs(b["munk_abs"])) > 1e-3          # while the printed form does not


def test_missing_column_names_it(sea):
    cols = series(sea, lambda eta, t, rng: rng.normal(0, 0.3, (t.size, 3)))
    del cols["waves.tau_E.M"]
    with pytest.raises(SystemExit, match="waves.tau_E.M"):
        mb.budget(cols, sea)


def test_the_finer_terms_vanish_without_rotation_and_the_froude_krylov_moment_is_its_law(sea):
    """--finer: with q = 0 neither the strips' own velocity nor the frame's rotation adds
    anything; the Froude-Krylov moment is -z_B (B/g) times the body-frame surge acceleration
    of the sea at the centre (from WaveComponents.acceleration, rotated here)."""
    cols = series(sea, lambda eta, t, rng: np.c_[rng.normal(0, 0.3, (t.size, 2)), np.zeros(t.size)])
    terms = mb.finer_terms(cols, sea)
    assert not terms["strip_velocity"].any() and not terms["fluid_acceleration"].any()
    eta = np.stack([cols[f"vehicle.eta.{k}"] for k in ("x", "depth", "theta")], 1)
    du, dw = sea.waves.acceleration(eta[:, 0], frames.depth_to_z(eta[:, 1]), cols["time"])
    ax = np.cos(eta[:, 2]) * du + np.sin(eta[:, 2]) * dw      # body x = (cos theta, sin theta), z up
    fk = terms["froude_krylov_moment"]
    np.testing.assert_allclose(fk[:, 2], -TABLE_II.z_B * TABLE_II.B / TABLE_II.g * ax, rtol=1e-9, atol=1e-12)
    assert not fk[:, :2].any()
    turning = mb.finer_terms(series(sea, lambda eta, t, rng: rng.normal(0, 0.3, (t.size, 3))), sea)
    assert np.abs(turning["strip_velocity"][:, 2]).max() > 1e-3 and np.abs(turning["fluid_acceleration"]).max() > 1e-3
