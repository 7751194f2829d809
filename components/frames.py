"""Frame conventions: the one place where frames are converted (docs/architecture.md, "Frames").

Wave frame
    x along the direction of wave travel, buoy at x = 0, z **up**, z = 0 at still water,
    seabed at z = -d.
Vehicle (earth-fixed, NED-like in the x-z plane, Fossen)
    eta = [x, depth, theta]: x as in the wave frame, depth positive **down**,
    pitch theta positive nose-up.
Body frame (Fossen)
    x forward, z down; nu = [u, w, q].

Kinematics (paper eq. 1, eta_dot = J(eta) nu), for the x-z plane:

    J(theta) = [[cos, sin, 0], [-sin, cos, 0], [0, 0, 1]]

so a vehicle pitched nose-up (theta > 0) moving forward (u > 0) loses depth.
Every function here works on numpy arrays and on CasADi symbols alike.
"""
from __future__ import annotations

import numpy as np


def _lib(x):
    """numpy for numbers and arrays, casadi for symbols."""
    if type(x).__module__.startswith("casadi"):
        import casadi
        return casadi
    return np


def depth_to_z(depth):
    """Vehicle depth (positive down) to wave-frame z (positive up)."""
    return -depth


def z_to_depth(z):
    """Wave-frame z (positive up) to vehicle depth (positive down)."""
    return -z


def wave_velocity_to_body(u_p, w_p_up, theta):
    """Rotate a wave-frame particle velocity [u_p, w_p] (w_p positive up) into the body
    frame [nu_x, nu_z] (nu_z positive down): nu_p = R_y(theta)^T [u_p, -w_p]."""
    lib = _lib(theta)
    c, s = lib.cos(theta), lib.sin(theta)
    w_down = -w_p_up
    # Inverse of the kinematic rotation J (orthogonal): body = J^T earth.
    nu_x = c * u_p - s * w_down
    nu_z = s * u_p + c * w_down
    return nu_x, nu_z


def body_to_earth_velocity(u, w, theta):
    """[x_dot, depth_dot] from body velocities [u, w] (paper eq. 1)."""
    lib = _lib(theta)
    c, s = lib.cos(theta), lib.sin(theta)
    return c * u + s * w, -s * u + c * w


def hull_point(x, depth, theta, x_body):
    """Earth position (x, depth) of the point at body coordinate x' along the hull axis."""
    lib = _lib(theta)
    return x + x_body * lib.cos(theta), depth - x_body * lib.sin(theta)
