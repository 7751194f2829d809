"""Discrete-time stability of the sampled cascaded PD loop (paper eq. `PIDcontrol`).

The loop analysed is the one the co-simulation runs: at t_k the controller reads the state,
computes mu_k, and the vehicle integrates [t_k, t_k + dt] with mu_k held (zero-order hold,
docs/architecture.md "Sampling"), so there is no extra delay. About rest (nu = 0, theta = 0, error 0)
the body-frame rotation of the error is the identity and the quadratic drag has zero slope,
so the loop is linear:

    plant (ZOH, exact):  s_{k+1} = A_d s_k + B_d mu_k
    controller:          e_k = -C_p s_k                  (regulation to a fixed reference)
                         mu_k = K_v (K_p e_k + K_d c (e_k - e_{k-1}) - C_v s_k)
                         c = 1 ("difference") or 1/dt ("rate")

with the previous error e_{k-1} as controller state. The closed loop's discrete poles are the
eigenvalues of the map (s_k, e_{k-1}) -> (s_{k+1}, e_k); it is stable iff all lie inside the
unit circle, and the largest modulus is the per-step decay factor of the slowest mode.

The plant comes from the vehicle's own model (``components.vehicle``): :func:`linearise_vehicle`
differentiates its ``rhs`` and ``mu_to_tau`` numerically at rest, nothing is re-derived here.
:func:`dof_plants` keeps the diagonal (per-DoF) part, each DoF with its own diagonal
inertia M_ii (for pitch I_y + M_qdot, as Table II reads) and the others held;
:func:`coupled_poles` keeps the full 3-DoF coupling (the surge-pitch added mass X_qdot, large
next to the pitch inertia) as a check on the per-DoF reading. :func:`gain_margin` gives the
factor on tau_max at which a DoF loses stability, with ``delay=1`` for a Jacobi master.

In the frequency domain, :func:`loop_response` is the loop gain L(z) broken at mu,
:func:`loop_margins` its gain, phase and delay margins (with the pole radius, also with one
more step of delay), :func:`disturbance_response` the closed loop's position response to a
load; :func:`design_dof` picks the gains of cpd.py's table by ``DESIGN_RULE``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Dict, Tuple

import numpy as np
from scipy.linalg import expm

from .. import checks
from ..parameters import TABLE_II, BlueROV2

DOFS = ("surge", "heave", "pitch")
DERIVATIVES = ("difference", "rate")


@dataclass(frozen=True)
class DofPlant:
    """One DoF linearised about rest: inertia * v_dot = -damping * v - stiffness * x
    + tau_max * mu, x_dot = v (x the position or pitch angle, v the body velocity)."""

    name: str
    inertia: float     # kg or kg m^2 (rigid body + added)
    damping: float     # kg/s or kg m^2/s (linear drag)
    stiffness: float   # N/m or N m/rad (restoring; pitch only)
    tau_max: float     # N or N m per unit mu (thrust scaling)

    def continuous(self) -> Tuple[np.ndarray, np.ndarray]:
        """(A, B) of s = [x, v], s_dot = A s + B mu."""
        A = np.array([[0.0, 1.0], [-self.stiffness / self.inertia, -self.damping / self.inertia]])
        B = np.array([[0.0], [self.tau_max / self.inertia]])
        return A, B


def _derivative_factor(derivative: str, dt: float) -> float:
    if derivative not in DERIVATIVES:
        raise ValueError(f"derivative must be one of {DERIVATIVES}, got {derivative!r}")
    return 1.0 if derivative == "difference" else 1.0 / dt


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> Tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (A_d, B_d) over dt."""
    n, m = B.shape
    E = expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return E[:n, :n], E[:n, n:]


def closed_loop_matrix(A: np.ndarray, B: np.ndarray, C_p: np.ndarray, C_v: np.ndarray,
                       Kp, Kd, Kv, dt: float, derivative: str, delay: int = 0) -> np.ndarray:
    """The sampled closed-loop map of the cascaded PD, state (s_k, e_{k-1}, mu_{k-1}, ...,
    mu_{k-delay}) -> its value at k + 1.

    A, B: continuous plant; C_p, C_v select the controlled positions and body velocities
    (one row per controlled DoF); Kp, Kd, Kv: per-DoF gains (length = rows of C_p).
    ``delay`` whole steps pass between reading the state and applying mu (0 in the
    Gauss-Seidel loop; 1 when the master runs the controller and the vehicle in parallel,
    Jacobi).
    """
    c = _derivative_factor(derivative, dt)
    delay = checks.integer("delay", delay, minimum=0)
    Kp, Kd, Kv = (np.diag(np.atleast_1d(np.asarray(g, dtype=float))) for g in (Kp, Kd, Kv))
    Ad, Bd = zoh(A, B, dt)
    n, m = Bd.shape
    p = C_p.shape[0]
    # mu_k = F_s s_k + F_e e_{k-1} = Kv [ -(Kp + c Kd) C_p s_k - C_v s_k - c Kd e_{k-1} ]
    F_s = -Kv @ ((Kp + c * Kd) @ C_p + C_v)
    F_e = -Kv @ (c * Kd)
    size = n + p + delay * m
    M = np.zeros((size, size))
    M[n:n + p, :n] = -C_p                                    # e_k = -C_p s_k
    if delay == 0:
        M[:n, :n] = Ad + Bd @ F_s
        M[:n, n:n + p] = Bd @ F_e
    else:
        M[:n, :n] = Ad
        M[:n, size - m:] = Bd                                # apply mu_{k-delay}
        M[n + p:n + p + m, :n] = F_s                         # store mu_k
        M[n + p:n + p + m, n:n + p] = F_e
        for i in range(1, delay):                            # shift the register
            M[n + p + i * m:n + p + (i + 1) * m, n + p + (i - 1) * m:n + p + i * m] = np.eye(m)
    return M


def dof_poles(plant: DofPlant, Kp: float, Kd: float, Kv: float, dt: float = 0.1,
              derivative: str = "difference", delay: int = 0) -> np.ndarray:
    """Discrete closed-loop poles of one DoF (3 + delay of them: position, velocity, previous
    error, pending controls), sorted by decreasing modulus."""
    A, B = plant.continuous()
    M = closed_loop_matrix(A, B, np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]),
                           Kp, Kd, Kv, dt, derivative, delay)
    z = np.linalg.eigvals(M)
    return z[np.argsort(-np.abs(z), kind="stable")]


def spectral_radius(poles: np.ndarray) -> float:
    """Largest pole modulus: < 1 stable; the slowest mode decays as radius**k."""
    return float(np.max(np.abs(poles)))


# ---------------------------------------------------------------------------------------------
# The plant from the vehicle's own model.

def linearise_vehicle(params: BlueROV2 = TABLE_II, depth: float = 8.0, eps: float = 1e-7):
    """(A, B) of the vehicle at rest, s = [x, depth, theta, u, w, q], input mu, from central
    differences of ``components.vehicle.dynamics.rhs`` and ``thrusters.mu_to_tau``."""
    from ..vehicle import dynamics, thrusters  # the vehicle's own model, not a copy

    s0 = np.array([0.0, depth, 0.0, 0.0, 0.0, 0.0])
    zero3 = np.zeros(3)

    def f(s, mu):
        return np.asarray(dynamics.rhs(s, np.asarray(thrusters.mu_to_tau(mu, params)), zero3,
                                       params), dtype=float).reshape(-1)

    A = np.empty((6, 6))
    for j in range(6):
        d = np.zeros(6)
        d[j] = eps
        A[:, j] = (f(s0 + d, zero3) - f(s0 - d, zero3)) / (2 * eps)
    B = np.empty((6, 3))
    for j in range(3):
        d = np.zeros(3)
        d[j] = eps
        B[:, j] = (f(s0, d) - f(s0, -d)) / (2 * eps)
    return A, B


def dof_plants(params: BlueROV2 = TABLE_II) -> Dict[str, DofPlant]:
    """Per-DoF plants (diagonal part of the vehicle linearisation).

    From the linearisation, M^-1 = d nu_dot / d tau is recovered via the thrust scaling
    tau_max, then inertia_i = M_ii, damping_i = -(M dnu_dot/dnu)_ii and
    stiffness_i = -(M dnu_dot/deta)_ii."""
    from ..vehicle import thrusters

    A, B = linearise_vehicle(params)
    tau_max = np.asarray(thrusters.tau_max(params), dtype=float).reshape(3)
    Minv = B[3:, :] / tau_max[None, :]          # d nu_dot / d tau
    M = np.linalg.inv(Minv)
    D = -M @ A[3:, 3:]
    K = -M @ A[3:, :3]
    return {name: DofPlant(name, float(M[i, i]), float(D[i, i]), float(K[i, i]), float(tau_max[i]))
            for i, name in enumerate(DOFS)}


def coupled_poles(Kp, Kd, Kv, dt: float = 0.1, derivative: str = "difference",
                  params: BlueROV2 = TABLE_II, delay: int = 0) -> np.ndarray:
    """Discrete poles of the full 3-DoF linearised loop (9 + 3 delay), sorted by modulus."""
    A, B = linearise_vehicle(params)
    C_p = np.hstack([np.eye(3), np.zeros((3, 3))])
    C_v = np.hstack([np.zeros((3, 3)), np.eye(3)])
    z = np.linalg.eigvals(closed_loop_matrix(A, B, C_p, C_v, Kp, Kd, Kv, dt, derivative, delay))
    return z[np.argsort(-np.abs(z), kind="stable")]


def cpd_poles(Kp, Kd, Kv, dt: float = 0.1, derivative: str = "difference",
              params: BlueROV2 = TABLE_II, delay: int = 0) -> Dict[str, np.ndarray]:
    """Per-DoF discrete closed-loop poles {"surge": ..., "heave": ..., "pitch": ...}."""
    Kp, Kd, Kv = (checks.finite(n, g, shape=(3,)) for n, g in (("Kp", Kp), ("Kd", Kd), ("Kv", Kv)))
    dt = checks.positive("dt", dt)
    plants = dof_plants(params)
    return {name: dof_poles(plants[name], Kp[i], Kd[i], Kv[i], dt, derivative, delay)
            for i, name in enumerate(DOFS)}


def gain_margin(plant: DofPlant, Kp: float, Kd: float, Kv: float, dt: float = 0.1,
                derivative: str = "difference", delay: int = 0, upper: float = 100.0) -> float:
    """The factor on tau_max at which the sampled loop first loses stability (1.0 if it is
    unstable as is; ``upper`` if it stays stable up to it), by bisection after a scan."""
    def radius(g):
        return spectral_radius(dof_poles(replace(plant, tau_max=plant.tau_max * g),
                                         Kp, Kd, Kv, dt, derivative, delay))

    if radius(1.0) >= 1.0:
        return 1.0
    grid = np.geomspace(1.0, upper, 200)
    for lo, hi in zip(grid[:-1], grid[1:]):
        if radius(hi) >= 1.0:
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
            return float(0.5 * (lo + hi))
    return float(upper)


# ---------------------------------------------------------------------------------------------
# Frequency-domain margins and the gain design (cpd.py's table).

@lru_cache(maxsize=64)
def _plant_zoh(plant: DofPlant, dt: float):
    """ZOH of one DoF, cached: the design search evaluates thousands of gains per plant."""
    return zoh(*plant.continuous(), dt)


def _sampled_plant(plant: DofPlant, w: np.ndarray, dt: float):
    """(P_x, P_v)(e^{j w dt}) = [1 0; 0 1] (zI - A_d)^-1 B_d of the ZOH-sampled DoF (2x2 inverse
    written out, vectorised over w)."""
    Ad, Bd = _plant_zoh(plant, dt)
    z = np.exp(1j * np.asarray(w, dtype=float) * dt)
    a, b, c, d = Ad[0, 0], Ad[0, 1], Ad[1, 0], Ad[1, 1]
    det = (z - a) * (z - d) - b * c
    P_x = ((z - d) * Bd[0, 0] + b * Bd[1, 0]) / det
    P_v = (c * Bd[0, 0] + (z - a) * Bd[1, 0]) / det
    return P_x, P_v


def loop_response(plant: DofPlant, Kp: float, Kd: float, Kv: float, w, dt: float = 0.1,
                  derivative: str = "difference", delay: int = 0) -> np.ndarray:
    """The loop gain L(e^{j w dt}) broken at the plant input mu (negative feedback: the loop
    is mu -> plant -> controller -> -mu), at angular frequencies ``w`` (rad/s, below the
    Nyquist frequency pi / dt).

    Plant: the ZOH-sampled DoF, position P_x(z) and velocity P_v(z) per unit mu; controller
    (eq. `PIDcontrol` as cpd.py reads it): mu = K_v (K_p e + c K_d (1 - z^-1) e - v) with
    e = -x, so L(z) = z^-delay K_v [ (K_p + c K_d (1 - z^-1)) P_x(z) + P_v(z) ]."""
    c = _derivative_factor(derivative, dt)
    delay = checks.integer("delay", delay, minimum=0)
    w = np.atleast_1d(np.asarray(w, dtype=float))
    P_x, P_v = _sampled_plant(plant, w, dt)
    z = np.exp(1j * w * dt)
    L = Kv * ((Kp + c * Kd * (1.0 - 1.0 / z)) * P_x + P_v) * z ** (-delay)
    return L


@dataclass(frozen=True)
class Margins:
    """Stability margins of one sampled DoF loop (``loop_margins``)."""

    radius: float           # largest closed-loop pole modulus (per-step decay of the slowest mode)
    gain_margin: float      # factor on the loop gain (on tau_max) to the stability limit
    phase_margin: float     # deg, 180 + arg L at the gain crossover |L| = 1 (inf: no crossover)
    crossover: float        # rad/s, the gain crossover frequency (nan: none)
    delay_margin: float     # s, the extra pure delay the loop tolerates: PM / crossover
    stiffness: float        # N/m or N m/rad, K_v K_p tau_max: the thrust per unit steady error
    damping: float          # N s/m or N m s/rad, K_v tau_max: the thrust per unit velocity
    radius_delayed: float   # the pole radius with one more step of delay (a Jacobi master)


def loop_margins(plant: DofPlant, Kp: float, Kd: float, Kv: float, dt: float = 0.1,
                 derivative: str = "difference", delay: int = 0, n: int = 4000) -> Margins:
    """Gain and phase margin of ``loop_response`` on a frequency grid up to Nyquist (the
    crossings refined by interpolation), the delay margin, and the closed-loop pole radius.
    The gain margin here is the smallest 1 / |L| where the phase crosses -180 deg; it agrees
    with :func:`gain_margin` (the pole-based bisection) when the loop is stable."""
    w = np.linspace(1e-4, np.pi / dt, n)
    L = loop_response(plant, Kp, Kd, Kv, w, dt, derivative, delay)
    mag = np.abs(L)
    phase = np.unwrap(np.angle(L))
    gm = np.inf
    # -180 deg crossings (and -180 - 360 k): where the imaginary part changes sign with Re < 0.
    im = L.imag
    for i in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]:
        f = im[i] / (im[i] - im[i + 1])
        re = L.real[i] + f * (L.real[i + 1] - L.real[i])
        if re < 0.0:
            gm = min(gm, -1.0 / re)
    # At Nyquist the loop of a sampled system is real: a negative value there is a crossing.
    if abs(im[-1]) < 1e-12 * max(mag[-1], 1e-300) and L.real[-1] < 0.0:
        gm = min(gm, -1.0 / L.real[-1])
    pm, wc = np.inf, np.nan
    above = mag >= 1.0
    for i in np.nonzero(above[:-1] & ~above[1:])[0]:        # last downward crossing counts
        f = (mag[i] - 1.0) / (mag[i] - mag[i + 1])
        wc = w[i] + f * (w[i + 1] - w[i])
        ph = phase[i] + f * (phase[i + 1] - phase[i])
        pm = min(pm, float(np.degrees(ph) % 360.0 - 180.0))
    dm = np.radians(pm) / wc if np.isfinite(pm) and wc > 0 else np.inf
    radius = spectral_radius(dof_poles(plant, Kp, Kd, Kv, dt, derivative, delay))
    delayed = spectral_radius(dof_poles(plant, Kp, Kd, Kv, dt, derivative, delay + 1))
    return Margins(radius, float(gm), float(pm), float(wc), float(dm),
                   float(Kv * Kp * plant.tau_max), float(Kv * plant.tau_max), delayed)


def disturbance_response(plant: DofPlant, Kp: float, Kd: float, Kv: float, w, dt: float = 0.1,
                         derivative: str = "difference", delay: int = 0) -> np.ndarray:
    """|x / d| at ``w`` (rad/s): the position (or pitch angle) per unit load d (N or N m)
    entering beside the thrust, with the loop closed: P_x / tau_max / (1 + L). The wave
    loads' band (peak periods 7-9 s, W1-W3) is where this sets the tracking error."""
    _derivative_factor(derivative, dt)     # validates derivative
    w = np.atleast_1d(np.asarray(w, dtype=float))
    P_x, _ = _sampled_plant(plant, w, dt)
    L = loop_response(plant, Kp, Kd, Kv, w, dt, derivative, delay)
    return np.abs(P_x / plant.tau_max / (1.0 + L))


# The design rule of cpd.py's gain table.
DESIGN_RULE = {
    "gain_margin": 2.5,     # the thrust may be 2.5 times what Table II says before instability
    "phase_margin": 45.0,   # deg
    "delay_margin": 0.075,  # s: three quarters of a step of extra lag (the EKF, the compute)
    "radius": 0.95,         # no closed-loop mode slower than 2 s
}
# Not in the rule: stability with one more step of delay (Margins.radius_delayed). The
# Gauss-Seidel master gives none; under Jacobi the controllers' lag_steps = 2 restores the
# undelayed loop. Asking for it as well caps the coupled pitch loop near the previous, soft
# gains (stiffness 9 N m/rad), which is what the rule is meant to fix.
WAVE_BAND = (0.5, 1.6)      # rad/s: the wave loads' band, peak periods 4-12 s around Table I's 7-9 s


def design_objective(plant: DofPlant, Kp: float, Kd: float, Kv: float, dt: float = 0.1,
                     derivative: str = "difference", band=WAVE_BAND) -> float:
    """The largest position (or angle) response per unit load over the wave band: what the
    design minimises (m/N or rad/(N m))."""
    return float(disturbance_response(plant, Kp, Kd, Kv, np.linspace(*band, 12), dt,
                                      derivative).max())


def meets_rule(m: Margins, rule=None) -> bool:
    """Whether margins ``m`` satisfy the design rule (``DESIGN_RULE`` by default)."""
    rule = DESIGN_RULE if rule is None else rule
    return (m.gain_margin >= rule["gain_margin"] and m.phase_margin >= rule["phase_margin"]
            and m.delay_margin >= rule["delay_margin"] and m.radius <= rule["radius"]
            and m.radius_delayed <= rule.get("radius_delayed", np.inf))


def design_dof(plant: DofPlant, Kp_grid, Kd_grid, step_gain_grid, dt: float = 0.1,
               derivative: str = "difference", rule=None):
    """The grid point (Kp, Kd, Kv) that minimises :func:`design_objective` among those that
    meet the design rule; Kv enters through the per-step velocity-loop gain
    g = Kv tau_max dt / inertia (the fraction of a velocity error the thrust removes in one
    step), the quantity the margins depend on. Returns (Kp, Kd, Kv, objective, Margins)."""
    best = None
    for g in step_gain_grid:
        Kv = float(g) * plant.inertia / (plant.tau_max * dt)
        for Kp in Kp_grid:
            for Kd in Kd_grid:
                m = loop_margins(plant, float(Kp), float(Kd), Kv, dt, derivative, n=800)
                if not meets_rule(m, rule):
                    continue
                obj = design_objective(plant, float(Kp), float(Kd), Kv, dt, derivative)
                if best is None or obj < best[3] - 1e-12:
                    best = (float(Kp), float(Kd), Kv, obj, m)
    return best
