"""Wave-induced loads tau_E = [X_E, Z_E, M_E] on the vehicle, eq. `wave_forces`.

    X_E = X_udot nudot_p,x + (X_u + X_uu |nu_p,x|) nu_p,x
    Z_E = Z_wdot nudot_p,z + (Z_w + Z_ww |nu_p,z|) nu_p,z
    M_E = -(1/L) integral_{-L/2}^{L/2} x' Z_E(x') dx'

with nu_p = R_y(theta)^T [u_p, w_p] the particle velocity of a ``WaveComponents`` sea
(eqs. `ParticleVelocityX/Z`) in the body frame. Coefficients are Table II magnitudes
(``components.parameters``), so a fluid moving forward/down pushes the vehicle
forward/down. The pose is in the vehicle convention (eta = [x, depth, theta], depth positive
down, theta positive nose-up); all frame conversions go through ``components.frames``.

Conventions (this docstring is the one place they are written down):

* Where: X_E and Z_E use the kinematics at the vehicle centre (x' = 0). M_E integrates the
  heave load over the hull length L = ``params.length`` by the midpoint rule with
  ``n_strips`` strips: the kinematics are evaluated at each strip's hull point
  (``frames.hull_point``, which follows the pitch), Z_E(x') is the heave formula above at
  that point, and Z_E(x')/L is the load per unit length, so M_E = -(1/n) sum_j x'_j Z_E(x'_j).
* Sign of M_E: body axes are Fossen's (x forward, z down, y to starboard) and pitch is
  positive nose-up. A force F = [0, 0, Z] at r = [x', 0, 0] has moment
  (r x F)_y = z' F_x - x' F_z = -x' Z. A downward (positive Z) load on the bow (x' > 0)
  therefore gives a negative, nose-down moment. The paper prints the integral with a plus
  sign, which in these axes would turn a bow-down load into a nose-up moment; we use the
  minus sign of r x F (pinned by ``tests/waves/test_waves_loads.py``).
* Particle acceleration in the inertia term: the analytic local time derivative
  (du_p/dt, dw_p/dt) at the hull point (``WaveComponents.acceleration``), rotated into the
  body frame with the current theta. It is what linear strip/Morison theory uses, and it is
  available in closed form for the true and for the predicted sea alike, with no numerical
  differentiation and no knowledge of the vehicle's motion. It neglects the convective
  acceleration (u_p . grad) u_p (second order in wave steepness), the change of the sampled
  point as the vehicle moves, (nu . grad) u_p (vehicle speed << celerity), and, unless
  ``physics.fluid_acceleration = "body"``, the rotation of the body frame, -q x nu_p.
* Drag, default (the paper's form): on the ABSOLUTE particle velocity nu_p; the vehicle's
  own damping D(nu) nu acts separately in the vehicle model.
* Drag, ``physics.drag = "relative"`` (older spelling ``relative_velocity=True``): in surge (at the centre) and heave (at the centre and
  at each strip, hence also in M_E)
      tau_E,drag = D(nu) nu - D(nu - nu_p)(nu - nu_p),   D(v) v = (lin + quad |v|) v,
  with nu = [u, w, q] the vehicle's body velocity, so that the vehicle's own damping
  -D(nu) nu plus tau_E,drag is exactly the drag on the relative velocity, -D(nu_r) nu_r,
  in surge and heave.
  A strip's own velocity is the centre's (u, w) by default (``physics.strip_velocity =
  "centre"``); with "rigid" the strip at x' moves at w - q x' and its heave drag is
  D(w - q x')(w - q x') - D(w - q x' - nu_p,z)(w - q x' - nu_p,z). Either way the load is
  zero without waves, so the vehicle model's pitch damping (M_q, M_qq), the drag of the
  hull rotating in still water, is not counted twice. With no waves (nu_p = 0) both drag
  forms give tau_E = 0; for a vehicle at rest they agree.
* Munk, ``physics.munk = "relative"`` (Fossen 2011, ch. 10): tau_E also carries
  C_A(nu) nu - C_A(nu_r) nu_r (:func:`munk_load`), nu_r = nu - nu_p with nu_p the body-frame
  particle velocity at the centre, so that the vehicle model's C_A(nu) nu becomes
  C_A(nu_r) nu_r.
* Inertia, ``physics.wave_inertia = "full"``: the inertia coefficients become X_udot + B/g
  and Z_wdot + B/g (Froude-Krylov, rho V = B / g) and M_E gains M_udot nudot_p,x (the
  off-diagonal entry of M_A nudot_p). ``froude_krylov_moment = "buoyancy"`` adds the moment
  -z_B (B/g) nudot_p,x of the surge Froude-Krylov force acting at the centre of buoyancy.
* Frame rotation, ``physics.fluid_acceleration = "body"``: the added-mass terms (not the
  Froude-Krylov force) multiply the rate of the body-frame components of nu_p,
  nudot_p + [-q nu_p,z, q nu_p,x] (per strip in heave). ``components.waves.physics``
  states every option.
* Validity: the vehicle centre must lie in the water column (0 <= depth <= d) and no hull
  point below the seabed. A hull point above z = 0 (a vehicle within L/2 of the surface)
  gets the kinematics of the series continued upwards (no stretching).
"""
from __future__ import annotations

import functools

import numpy as np

from .. import checks, frames, limits
from ..parameters import TABLE_II, BlueROV2
from .kinematics import WaveComponents
from .physics import Physics, from_flags

DEFAULT_N_STRIPS = 8


def strip_offsets(length: float, n_strips: int) -> np.ndarray:
    """Body x' [m] of the strip midpoints: -L/2 + (j + 1/2) L/n, j = 0..n-1."""
    length = checks.positive("length", length)
    n = checks.integer("n_strips", n_strips, minimum=1, maximum=limits.STRIPS)
    return (np.arange(n) + 0.5) * (length / n) - 0.5 * length


def _pose_array(name: str, value) -> np.ndarray:
    arr = checks.finite(name, value)
    if arr.ndim > 1:
        raise ValueError(f"{name} must be a scalar or a 1-D array, got shape {arr.shape}: "
                         f"{value!r}")
    return arr


@functools.lru_cache(maxsize=32)
def _points(length: float, n_strips: int) -> np.ndarray:
    """Body x' of the evaluation points: the centre, then the strip midpoints."""
    out = np.concatenate(([0.0], strip_offsets(length, n_strips)))
    out.setflags(write=False)
    return out


def _drag(v, linear: float, quadratic: float):
    """D(v) v = (linear + quadratic |v|) v, per DoF."""
    return (linear + quadratic * np.abs(v)) * v


def munk_load(nu, nu_px, nu_pz, params: BlueROV2):
    """C_A(nu) nu - C_A(nu_r) nu_r, nu_r = nu - [nu_px, nu_pz, 0]: what the relative Munk
    option adds to tau_E (``physics``), per row of nu (n, 3) with nu_p (n,) at the centre.

    C_A(v) v = [A_33 w q, -(A_11 u + A_15 q) q, (A_11 - A_33) u w + A_15 q w] for
    v = [u, w, q] (the added-mass part of ``dynamics.coriolis``)."""
    p = params

    def c_a(u, w, q):
        return np.stack([p.Z_wdot * w * q, -(p.X_udot * u + p.X_qdot * q) * q,
                         (p.X_udot - p.Z_wdot) * u * w + p.X_qdot * q * w], axis=-1)

    u, w, q = nu[:, 0], nu[:, 1], nu[:, 2]
    return c_a(u, w, q) - c_a(u - nu_px, w - nu_pz, q)


def _drag_slope(v, linear: float, quadratic: float):
    """d(D(v) v)/dv = linear + 2 quadratic |v|, per DoF."""
    return linear + 2.0 * quadratic * np.abs(v)


def velocity_jacobian(nu, nu_px, nu_pz, offsets, physics: Physics, params: BlueROV2) -> np.ndarray:
    """d tau_E / d nu (n, 3, 3), rows [X, Z, M], columns [u, w, q]: how the load's relative
    terms change with the vehicle's own velocity, at nu (n, 3) with the body-frame particle
    velocity nu_px, nu_pz (n, m) at the centre (column 0) and the strips (``offsets``). Zero
    for the paper's absolute forms. The Munk part is exact for any nu (the difference of two
    quadratic forms is affine in nu: C_A(nu) nu - C_A(nu_r) nu_r has the Jacobian of
    C_A(v) v at v = nu_p); the relative drag's is its slope D'(nu) - D'(nu_r), and with
    rigid strips (strip velocity w - q x') the pitch row gains d/dq = (1/n) sum x'^2 s(x'),
    s the strip's slope; the frame-rotation term (fluid_acceleration "body") is linear in q."""
    p = params
    n, m = nu_px.shape
    jac = np.zeros((n, 3, 3))
    scale = -1.0 / (m - 1)
    if physics.drag == "relative":
        u, w = nu[:, 0], nu[:, 1:2]
        if physics.strip_velocity == "rigid":
            w = w - nu[:, 2:3] * offsets
        jac[:, 0, 0] = _drag_slope(u, p.X_u, p.X_uu) - _drag_slope(u - nu_px[:, 0], p.X_u, p.X_uu)
        dz = _drag_slope(w, p.Z_w, p.Z_ww) - _drag_slope(w - nu_pz, p.Z_w, p.Z_ww)
        jac[:, 1, 1] = dz[:, 0]
        jac[:, 2, 1] = (dz[:, 1:] @ offsets[1:]) * scale
        if physics.strip_velocity == "rigid":
            # dZ(x')/dq = -x' s(x'), so the moment -(1/n) sum x' Z(x') gains (1/n) sum x'^2 s(x').
            jac[:, 2, 2] += (dz[:, 1:] @ (offsets[1:] * offsets[1:])) * -scale
    if physics.fluid_acceleration == "body":
        jac[:, 0, 2] += -p.X_udot * nu_pz[:, 0]
        jac[:, 1, 2] += p.Z_wdot * nu_px[:, 0]
        jac[:, 2, 2] += ((p.Z_wdot * nu_px[:, 1:]) @ offsets[1:]) * scale
        if physics.wave_inertia == "full":
            jac[:, 2, 2] += -p.M_udot * nu_pz[:, 0]
    if physics.munk == "relative":
        px, pz = nu_px[:, 0], nu_pz[:, 0]
        jac[:, 0, 2] += p.Z_wdot * pz
        jac[:, 1, 2] += -p.X_udot * px
        jac[:, 2, 0] += (p.X_udot - p.Z_wdot) * pz
        jac[:, 2, 1] += (p.X_udot - p.Z_wdot) * px
        jac[:, 2, 2] += p.X_qdot * pz
    return jac


def _evaluate(waves: WaveComponents, x, depth, theta, t, params: BlueROV2, n_strips: int,
              physics: Physics, nu, held: bool = False, jacobian: bool = False):
    """tau_E (n, 3) and the wave-frame (u_p, w_p) at the centre (each (n,)); with
    ``jacobian`` also d tau_E / d nu (n, 3, 3) (:func:`velocity_jacobian`).

    Inputs already validated: x, depth, theta, t finite 1-D arrays of one length n; nu None
    or finite of shape (n, 3). ``held``: the pose is the same in every row (a pose held over
    a horizon of times), so the hull points are too and the separable kernel
    ``WaveComponents._kinematics_held`` applies. Checks only that the vehicle is inside the
    water column.
    """
    if (depth < 0.0).any():
        raise ValueError(f"depth must be >= 0 m (vehicle below the still-water surface), "
                         f"got {depth[depth < 0.0][0]!r}")
    if (depth > waves.depth).any():
        raise ValueError(f"depth must be <= the water depth {waves.depth!r} m (above the "
                         f"seabed), got {depth[depth > waves.depth][0]!r}")
    offsets = _points(params.length, n_strips)
    n, m = x.size, offsets.size
    th = theta[:, None]
    xp, dp = frames.hull_point(x[:, None], depth[:, None], th, offsets)
    zp = frames.depth_to_z(dp)
    if (zp < -waves.depth).any():
        raise ValueError(f"the hull reaches below the seabed (z = {zp.min()!r} m < "
                         f"-{waves.depth!r} m) at depth {depth!r}, theta {theta!r}")
    if held:
        u, w, du, dw = waves._kinematics_held(xp[0], zp[0], t)
    else:
        u, w, du, dw = waves._kinematics(xp.ravel(), zp.ravel(), np.repeat(t, m))
        u, w, du, dw = u.reshape(n, m), w.reshape(n, m), du.reshape(n, m), dw.reshape(n, m)
    nu_px, nu_pz = frames.wave_velocity_to_body(u, w, th)
    nudot_px, nudot_pz = frames.wave_velocity_to_body(du, dw, th)

    p = params
    if physics.drag == "relative":
        uu, ww = nu[:, 0], nu[:, 1:2]
        if physics.strip_velocity == "rigid":
            ww = ww - nu[:, 2:3] * offsets   # each strip's own heave velocity w - q x'
        drag_x = _drag(uu, p.X_u, p.X_uu) - _drag(uu - nu_px[:, 0], p.X_u, p.X_uu)
        drag_z = _drag(ww, p.Z_w, p.Z_ww) - _drag(ww - nu_pz, p.Z_w, p.Z_ww)
    else:
        drag_x = _drag(nu_px[:, 0], p.X_u, p.X_uu)
        drag_z = _drag(nu_pz, p.Z_w, p.Z_ww)
    full = physics.wave_inertia == "full"
    body = physics.fluid_acceleration == "body"
    # Froude-Krylov: the displaced mass rho V = B / g accelerated with the fluid.
    m_fk = p.B / p.g if full else 0.0
    Z = (p.Z_wdot + m_fk) * nudot_pz + drag_z
    if body:   # M_A times the frame-rotation part of the body-frame rate, heave: +q nu_p,x(x')
        Z = Z + p.Z_wdot * (nu[:, 2:3] * nu_px)
    tau = np.empty((n, 3))
    tau[:, 0] = (p.X_udot + m_fk) * nudot_px[:, 0] + drag_x
    tau[:, 1] = Z[:, 0]
    tau[:, 2] = (Z[:, 1:] @ offsets[1:]) * (-1.0 / (m - 1))  # -(1/L) int x' Z dx'
    if full:
        tau[:, 2] += p.M_udot * nudot_px[:, 0]   # M_A nudot_p, pitch row (qdot_p = 0)
    if body:   # surge and the pitch row of M_A: the rotation part -q nu_p,z
        rot_x = -nu[:, 2] * nu_pz[:, 0]
        tau[:, 0] += p.X_udot * rot_x
        if full:
            tau[:, 2] += p.M_udot * rot_x
    if physics.froude_krylov_moment == "buoyancy":
        # The surge Froude-Krylov force acts at the centre of buoyancy, z_B above the origin.
        tau[:, 2] += -p.z_B * m_fk * nudot_px[:, 0]
    if physics.munk == "relative":
        tau += munk_load(nu, nu_px[:, 0], nu_pz[:, 0], p)
    if jacobian:
        if physics.needs_velocity:
            jac = velocity_jacobian(nu, nu_px, nu_pz, offsets, physics, p)
        else:
            jac = np.zeros((n, 3, 3))
        return tau, u[:, 0], w[:, 0], jac
    return tau, u[:, 0], w[:, 0]


def horizon_loads(waves: WaveComponents, x: float, depth: float, theta: float, times: np.ndarray,
                  params: BlueROV2, n_strips: int, physics: Physics, nu=None, jacobian: bool = False):
    """:func:`wave_loads` of one pose held over the times (n,) (the predictor's horizon), for
    a caller that has checked its inputs already (finite pose and times, ``physics`` a
    Physics, ``nu`` finite of shape (3,) when it needs one): the same arithmetic, so the same
    values bit for bit, without the per-call validation. Returns tau (n, 3) or, with
    ``jacobian``, (tau, d tau / d nu (n, 3, 3))."""
    n = times.size
    rows = None if nu is None else np.broadcast_to(nu, (n, 3))
    out = _evaluate(waves, np.full(n, x), np.full(n, depth), np.full(n, theta), times, params,
                    n_strips, physics, rows, n > 1, jacobian)
    return (out[0], out[3]) if jacobian else out[0]


def wave_loads(waves: WaveComponents, x, depth, theta, t, params: BlueROV2 = TABLE_II,
               n_strips: int = DEFAULT_N_STRIPS, relative_velocity: bool | None = None,
               nu=None, physics: Physics | str | None = None, jacobian: bool = False):
    """tau_E = [X_E, Z_E, M_E] [N, N, N m] on the vehicle, eq. `wave_forces`.

    x [m], depth [m, positive down], theta [rad, nose-up], t [s]: scalars, or 1-D arrays of
    one length n (scalars are broadcast), e.g. a predicted pose over a horizon. Returns
    shape (3,) for scalar inputs, (n, 3) otherwise. ``nu`` = [u, w, q] (shape (3,) or
    (n, 3)) is needed when ``physics`` has a relative term. ``physics``: a
    ``physics.Physics`` or a preset name (default "paper"); ``relative_velocity=True`` is the
    older spelling of drag "relative". Conventions: the module docstring. ``jacobian``: return
    (tau_E, d tau_E / d nu) with the Jacobian of shape (3, 3) or (n, 3, 3)
    (:func:`velocity_jacobian`; zero without relative terms).
    """
    if not isinstance(waves, WaveComponents):
        raise ValueError(f"waves must be a WaveComponents, got {type(waves).__name__}")
    if not isinstance(params, BlueROV2):
        raise ValueError(f"params must be a BlueROV2, got {type(params).__name__}")
    n_strips = checks.integer("n_strips", n_strips, minimum=1, maximum=limits.STRIPS)
    arrays = [_pose_array("x", x), _pose_array("depth", depth),
              _pose_array("theta", theta), _pose_array("t", t)]
    scalar = all(a.ndim == 0 for a in arrays)
    try:
        x, depth, theta, t = np.broadcast_arrays(*[np.atleast_1d(a) for a in arrays])
    except ValueError:
        raise ValueError("x, depth, theta and t must be scalars or arrays of one length, got "
                         f"shapes {[a.shape for a in arrays]}") from None
    n = x.size
    physics = from_flags(physics, relative_velocity)
    if physics.needs_velocity:
        if nu is None:
            raise ValueError(f"nu = [u, w, q] is needed with the relative terms of {physics}, "
                             f"got None")
        nu = checks.finite("nu", nu)
        if nu.shape == (3,):
            nu = np.broadcast_to(nu, (n, 3))
        elif nu.shape != (n, 3):
            raise ValueError(f"nu must have shape (3,) or ({n}, 3), got shape {nu.shape}: {nu!r}")
    # A scalar pose over several times (the predictor's horizon): the separable kernel.
    held = arrays[0].ndim == arrays[1].ndim == arrays[2].ndim == 0 and n > 1
    out = _evaluate(waves, x, depth, theta, t, params, n_strips, physics, nu, held, jacobian)
    if jacobian:
        tau, jac = out[0], out[3]
        return (tau[0], jac[0]) if scalar else (tau, jac)
    return out[0][0] if scalar else out[0]
