"""The finer load terms of the "full" physics preset (components.waves.physics): the strip's own
velocity -q x' in the relative drag, the frame-rotation term of the fluid acceleration in the
added-mass load, and the Froude-Krylov moment about the centre of buoyancy.

The reference is an independent implementation written here from first principles: its own
Airy kinematics (textbook a omega cosh k(z+d) / sinh kd form, its own dispersion solve), the
strip's velocity as the time derivative of the hull point's position on the moving rigid body,
the body-frame rate of the fluid velocity as the time derivative of its body-frame components
while the frame turns, and every moment as r x F. Its derivatives are central differences,
never the formulas of components.waves.loads. Also: each term's limit cases, its Jacobian
against finite differences of the load, the two other presets unchanged bit for bit, and the
NMPC's linearised model following the full load along a plan."""
import math

import numpy as np
import pytest

from components.parameters import TABLE_II
from components.vehicle import dynamics
from components.waves import loads
from components.waves.kinematics import WaveComponents
from components.waves.physics import PRESETS, Physics, resolve

G, D = TABLE_II.g, 54.0
AMPLITUDE = np.array([0.9, 0.5])
OMEGA = np.array([2 * math.pi / 9.0, 2 * math.pi / 5.5])
PHASE = np.array([0.4, 2.1])
N_STRIPS = 8
POSES = [(50.0, 3.0, 0.12, 12.3), (47.5, 5.0, -0.3, 99.9), (52.0, 8.0, 0.0, 301.0)]
NUS = [np.array([0.3, -0.15, 0.25]), np.array([-0.2, 0.4, -0.6])]
FULL = PRESETS["full"]
CONSISTENT = PRESETS["consistent"]


def wavenumber(omega):
    """omega^2 = g k tanh(k d) by Newton's method, from the deep-water guess."""
    k = omega ** 2 / G
    for _ in range(50):
        f = G * k * np.tanh(k * D) - omega ** 2
        k = k - f / (G * np.tanh(k * D) + G * k * D / np.cosh(k * D) ** 2)
    return k


K = wavenumber(OMEGA)
SEA = WaveComponents(amplitude=AMPLITUDE, omega=OMEGA, k=K, phase=PHASE, depth=D, second_order=False)


def airy(x, z, t):
    """Earth-frame (z up) particle velocity and local acceleration of the two components."""
    ph = K * x - OMEGA * t + PHASE
    ch, sh = np.cosh(K * (z + D)) / np.sinh(K * D), np.sinh(K * (z + D)) / np.sinh(K * D)
    v = np.array([np.sum(AMPLITUDE * OMEGA * ch * np.cos(ph)), np.sum(AMPLITUDE * OMEGA * sh * np.sin(ph))])
    a = np.array([np.sum(AMPLITUDE * OMEGA ** 2 * ch * np.sin(ph)), -np.sum(AMPLITUDE * OMEGA ** 2 * sh * np.cos(ph))])
    return v, a


def body_axes(theta):
    """The body x axis (forward) and z axis (down) in the earth frame (x, z up), nose-up theta."""
    return np.array([math.cos(theta), math.sin(theta)]), np.array([math.sin(theta), -math.cos(theta)])


def to_body(vec, theta):
    ex, ez = body_axes(theta)
    return np.array([vec @ ex, vec @ ez])


def hull_point(x, depth, theta, xs):
    ex, _ = body_axes(theta)
    return np.array([x, -depth]) + xs * ex


def strip_heave_velocity(theta, nu, xs, h=1e-5):
    """The body-z velocity of the hull point at x': the time derivative of its earth position
    while the body moves with nu = [u, w, q] (its centre at the body velocity, its pitch at q),
    projected on the body z axis."""
    ex, ez = body_axes(theta)
    centre_rate = nu[0] * ex + nu[1] * ez           # earth velocity of the centre, (x, z up)

    def position(s):     # relative to the centre's position at s = 0 (no cancellation)
        return s * centre_rate + xs * body_axes(theta + nu[2] * s)[0]
    return ((position(h) - position(-h)) / (2 * h)) @ ez


def body_rate(point, theta, q, t, h=1e-5):
    """d/dt of the body-frame components of the fluid velocity at a fixed point while the body
    frame turns at q: the fluid acceleration the body-frame added-mass equations use."""
    return (to_body(airy(*point, t + h)[0], theta + q * h) - to_body(airy(*point, t - h)[0], theta - q * h)) / (2 * h)


def drag(v, linear, quadratic):
    return (linear + quadratic * abs(v)) * v


def munk(nu, nu_p):
    """C_A(nu) nu - C_A(nu_r) nu_r from the vehicle's own Coriolis matrix (its added-mass part:
    C(nu) nu minus that of a hull with no added mass)."""
    none = TABLE_II.with_(X_udot=0.0, Z_wdot=0.0, X_qdot=0.0)

    def c_a(v):
        return dynamics.coriolis(v, TABLE_II) @ v - dynamics.coriolis(v, none) @ v
    return c_a(nu) - c_a(nu - np.array([nu_p[0], nu_p[1], 0.0]))


def first_principles(x, depth, theta, t, nu, physics):
    """tau_E of the consistent preset and of each finer term (``physics``), independently."""
    p = TABLE_II
    rho_v = p.B / p.g
    rigid = physics.strip_velocity == "rigid"
    rotating = physics.fluid_acceleration == "body"

    def point_load(xs):
        """Surge and heave force of the fluid at the hull point x' (per unit of the
        strip's share), the fluid's body-frame velocity there."""
        point = hull_point(x, depth, theta, xs)
        v, a = airy(*point, t)
        nu_p, accel = to_body(v, theta), to_body(a, theta)
        added = body_rate(point, theta, nu[2], t) if rotating else accel
        w_strip = strip_heave_velocity(theta, nu, xs) if rigid else nu[1]
        fx = p.X_udot * added[0] + rho_v * accel[0] + drag(nu[0], p.X_u, p.X_uu) - drag(nu[0] - nu_p[0], p.X_u, p.X_uu)
        fz = (p.Z_wdot * added[1] + rho_v * accel[1]
              + drag(w_strip, p.Z_w, p.Z_ww) - drag(w_strip - nu_p[1], p.Z_w, p.Z_ww))
        return fx, fz, nu_p, added, accel

    fx, fz, nu_p, added, accel = point_load(0.0)
    offsets = (np.arange(N_STRIPS) + 0.5) * p.length / N_STRIPS - 0.5 * p.length
    moment = 0.0
    for xs in offsets:      # r x F of each strip's heave force, the strip's share 1/n of it
        moment += np.cross([xs, 0.0, 0.0], [0.0, 0.0, point_load(xs)[1]])[1] / N_STRIPS
    moment += p.M_udot * added[0]                     # pitch row of M_A times the fluid's rate
    if physics.froude_krylov_moment == "buoyancy":    # the surge force at the centre of buoyancy
        moment += np.cross([0.0, 0.0, -p.z_B], [rho_v * accel[0], 0.0, 0.0])[1]
    return np.array([fx, fz, moment]) + munk(nu, nu_p)


def load(pose, nu, physics, **kw):
    x, depth, theta, t = pose
    return loads.wave_loads(SEA, x, depth, theta, t, nu=nu, physics=physics, n_strips=N_STRIPS, **kw)


SINGLE = {"strip_velocity": "rigid", "fluid_acceleration": "body", "froude_krylov_moment": "buoyancy"}
VARIANTS = [CONSISTENT, FULL] + [resolve("consistent", **{k: v}) for k, v in SINGLE.items()]
IDS = ["consistent", "full"] + list(SINGLE)


def test_the_full_preset_is_the_consistent_one_with_the_three_terms():
    assert FULL == Physics(munk="relative", drag="relative", wave_inertia="full", **SINGLE)
    assert PRESETS["paper"] == Physics()
    for name in ("paper", "consistent"):     # the finer terms are off in the other presets
        assert (PRESETS[name].strip_velocity, PRESETS[name].fluid_acceleration,
                PRESETS[name].froude_krylov_moment) == ("centre", "earth", "none")
    assert resolve("full", froude_krylov_moment="none").froude_krylov_moment == "none"
    assert FULL.needs_velocity and Physics(fluid_acceleration="body").needs_velocity


@pytest.mark.parametrize("physics", VARIANTS, ids=IDS)
@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("nu", NUS, ids=["nu0", "nu1"])
def test_the_load_equals_the_first_principles_load(physics, pose, nu):
    """Every term at once, against the independent implementation (its central differences
    of the strip positions and of the rotating frame's components set the tolerance)."""
    want = first_principles(*pose, nu, physics)
    np.testing.assert_allclose(load(pose, nu, physics), want, rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("term", list(SINGLE))
@pytest.mark.parametrize("pose", POSES)
def test_each_term_alone_is_the_first_principles_difference(term, pose):
    """What a term adds to the consistent load, computed here and in the code (the term alone,
    so that a term cannot hide in the rounding of the others): the pitch moment of the rigid
    strips' drag, the surge, heave and pitch of the frame rotation, the Froude-Krylov moment."""
    nu = NUS[1]
    physics = resolve("consistent", **{term: SINGLE[term]})
    want = first_principles(*pose, nu, physics) - first_principles(*pose, nu, CONSISTENT)
    got = load(pose, nu, physics) - load(pose, nu, CONSISTENT)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-8)
    if term != "fluid_acceleration":       # moments only: the surge and heave are the centre's
        assert got[0] == 0.0 and got[1] == 0.0
    assert abs(got).max() > 1e-3           # a term that is there


def test_rigid_strips_differ_only_through_the_quadratic_drag_and_vanish_without_rotation():
    pose, nu = POSES[0], NUS[0]
    rigid = resolve("consistent", strip_velocity="rigid")
    no_quadratic = TABLE_II.with_(Z_ww=0.0)
    x, depth, theta, t = pose
    a = loads.wave_loads(SEA, x, depth, theta, t, nu=nu, physics=rigid, params=no_quadratic)
    b = loads.wave_loads(SEA, x, depth, theta, t, nu=nu, physics=CONSISTENT, params=no_quadratic)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    no_rotation = nu * [1.0, 1.0, 0.0]
    assert np.array_equal(load(pose, no_rotation, rigid), load(pose, no_rotation, CONSISTENT))


def test_a_hull_carried_by_the_water_gets_no_added_mass_reaction_with_the_rotating_frame():
    """A hull whose centre moves with the water (nu_r = 0) while it turns at q: its body-frame
    velocity is nu_p(t) in the turning frame (the sampled point held fixed, as the load model
    holds it), so the vehicle model's added-mass inertia M_A nudot (nudot from differences of
    that velocity) must be what the added-mass load supplies. It is with fluid_acceleration
    "body"; the earth-frame form leaves M_A (-q x nu_p) over."""
    x, depth, theta, t = POSES[0]
    q = 0.4
    centre = hull_point(x, depth, theta, 0.0)
    nu_p = to_body(airy(*centre, t)[0], theta)
    nudot = body_rate(centre, theta, q, t)            # the hull's own body-frame acceleration
    no_drag = TABLE_II.with_(X_u=0.0, X_uu=0.0, Z_w=0.0, Z_ww=0.0)   # the paper's inertia: M_A only
    nu = np.array([nu_p[0], nu_p[1], q])
    for form, leftover in (("body", 0.0), ("earth", 1.0)):
        tau = loads.wave_loads(SEA, x, depth, theta, t, nu=nu, n_strips=1, params=no_drag,
                               physics=Physics(fluid_acceleration=form))
        rotation = np.array([-q * nu_p[1], q * nu_p[0]])
        np.testing.assert_allclose(no_drag.X_udot * nudot[0] - tau[0], leftover * no_drag.X_udot * rotation[0],
                                   rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(no_drag.Z_wdot * nudot[1] - tau[1], leftover * no_drag.Z_wdot * rotation[1],
                                   rtol=1e-7, atol=1e-7)


def test_the_froude_krylov_moment_pitches_the_nose_down_under_a_forward_pressure_gradient():
    """At a crest's quarter phase the fluid accelerates forward at the centre; the force there
    acts z_B above the centre of gravity, so the moment is negative (nose down) and equals
    -z_B (B/g) times the surge acceleration."""
    t = 0.0
    for x in np.linspace(40.0, 60.0, 41):
        _, a = airy(x, -4.0, t)
        if a[0] > 0.3:
            break
    assert a[0] > 0.3
    fk = resolve("consistent", froude_krylov_moment="buoyancy")
    nu = np.zeros(3)
    extra = load((x, 4.0, 0.0, t), nu, fk) - load((x, 4.0, 0.0, t), nu, CONSISTENT)
    assert extra[2] < 0.0
    assert extra[2] == pytest.approx(-TABLE_II.z_B * TABLE_II.B / TABLE_II.g * a[0], rel=1e-9)


@pytest.mark.parametrize("physics", VARIANTS, ids=IDS)
@pytest.mark.parametrize("pose", POSES)
def test_the_velocity_jacobian_equals_finite_differences(physics, pose):
    """d tau_E / d nu (which the DSWP outputs as dtau_dnu and the NMPC's model uses) against
    central differences of the load; with rigid strips it gains the q column of the drag."""
    nu = NUS[0]
    tau, jac = load(pose, nu, physics, jacobian=True)
    np.testing.assert_array_equal(tau, load(pose, nu, physics))
    h = 1e-6
    fd = np.empty((3, 3))
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        fd[:, j] = (load(pose, nu + step, physics) - load(pose, nu - step, physics)) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-7)
    if physics.strip_velocity == "rigid" or physics.fluid_acceleration == "body":
        assert abs(jac[2, 2] - load(pose, nu, CONSISTENT, jacobian=True)[1][2, 2]) > 1e-4


@pytest.mark.parametrize("bad, match", [
    ({"strip_velocity": "rigid"}, "strip_velocity = 'rigid' needs drag = 'relative'"),
    ({"froude_krylov_moment": "buoyancy"}, "froude_krylov_moment = 'buoyancy' needs wave_inertia = 'full'"),
    ({"fluid_acceleration": "spinning"}, "fluid_acceleration must be one of"),
])
def test_a_term_without_the_term_it_refines_is_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        resolve("paper", **bad)
    with pytest.raises(ValueError, match="drag"):
        resolve("full", drag="absolute")


def test_the_nmpc_model_follows_the_full_load_along_its_plan():
    """The NMPC's stage load tau_pred + dtau_dnu (nu_k - nu_hat) against the full load evaluated
    at the stage's velocity: second order in the velocity change (the rotation term is linear
    in q, the drag quadratic), and far closer than the load held at the estimate."""
    from components.control.nmpc_ocp import OcpConfig, shooting_step
    pose = POSES[0]
    nu_hat = NUS[0]
    tau_hat, jac = load(pose, nu_hat, FULL, jacobian=True)
    F_lin, F_held = shooting_step(OcpConfig(load_velocity=True)), shooting_step(OcpConfig())
    mu = np.array([0.3, -0.2, 0.1])
    errors, held = [], []
    for scale in (0.05, 0.025):
        dnu = scale * np.array([0.5, 0.4, 0.8])
        x = np.concatenate([pose[:3], nu_hat + dnu])
        want = F_held(x, mu, load(pose, nu_hat + dnu, FULL)).full().ravel()
        errors.append(np.abs(F_lin(x, mu, tau_hat, jac.ravel(), nu_hat).full().ravel() - want).max())
        held.append(np.abs(F_held(x, mu, tau_hat).full().ravel() - want).max())
    assert errors[0] / errors[1] > 3.5 and errors[1] < 0.25 * held[1]
