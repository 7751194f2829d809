"""The square inspection mission (paper, Section "Scenario Configuration").

The paper's mission starts and ends at (x, z) = (50, -8) m with z up, i.e. (x, depth) =
(50, 8) m here (depth positive down, ``components.frames``). It translates forward 5 m,
ascends 5 m, translates back 5 m and descends 5 m to the start, "all whilst minimising pitch
displacement" (pitch reference 0). "The reference state of the vehicle was specified as a
vector of uniformly spaced points between each corner of the trajectory and was defined prior
to beginning the mission."

Layout of the points (the choice made here)
--------------------------------------------
The mission is precomputed once, at construction, as ``K + 1`` points p_0 .. p_K spaced by
``dt`` in time over ``[mission_start, mission_start + mission_duration]`` with
``K = mission_duration / dt``. The four legs are equal (length ``side``), so each takes
``K / 4`` steps and the points are uniformly spaced along each leg, ``side / (K / 4)`` apart
(5 m / 750 = 6.67 mm at the defaults, a constant speed of side / (duration / 4) = 0.0667 m/s).
Corner i (i = 0..4) is p_{i K/4}, reached exactly at ``mission_start + i * mission_duration / 4``.

The reference at time t is the point of the step containing t: with the integer step index

    k(t) = floor((t - mission_start) / dt + 1e-6)

(the 1e-6 step tolerance makes a grid time t_k = t_0 + k h that carries rounding error, e.g.
300.00000000000006 or 299.99999999999994, land on its own step), clipped to [0, K]. Before
the mission the reference therefore holds the start point p_0 and after it the end point p_K
(= p_0, the square is closed). The horizon at t is p_{k(t)}, p_{k(t)+1}, ..., p_{k(t)+N}
(clipped), built from integer indices only, so ``horizon(t)[j] == reference(t + j dt)``.

Parameters ``mission_duration`` must be a whole number of ``4 dt`` so that the corners lie on
points; ``start_depth - side`` (the depth of the top leg) must stay below the surface (> 0).
"""
from __future__ import annotations

from typing import Dict

import numpy as np

from .. import checks
from ..component import Component

# Fraction of a step within which a time is taken to be on the step's grid point.
_GRID_TOL = 1e-6


def leg_steps(mission_duration: float, dt: float) -> int:
    """The steps of each of the four legs; raise unless ``mission_duration`` is a positive
    whole number of ``4 dt`` (the corners on the sample grid, module docstring)."""
    legs = mission_duration / (4.0 * dt)
    steps = int(round(legs))
    if steps < 1 or abs(legs - steps) > 1e-9 * max(1.0, legs):
        raise ValueError(
            f"mission_duration must be a positive multiple of 4*dt = {4.0 * dt!r}, got "
            f"mission_duration={mission_duration!r}")
    return steps


class SquareMission:
    """Precomputed square mission: ``reference(t) -> [x, depth, theta]`` and
    ``horizon(t) -> (N + 1, 3)`` (paper, Section "Scenario Configuration")."""

    def __init__(self, start_x: float = 50.0, start_depth: float = 8.0, side: float = 5.0,
                 mission_start: float = 300.0, mission_duration: float = 300.0,
                 dt: float = 0.1, horizon: int = 20):
        self.start_x = float(checks.finite("start_x", start_x, shape=()))
        self.start_depth = checks.positive("start_depth", start_depth)
        self.side = checks.positive("side", side)
        self.mission_start = checks.non_negative("mission_start", mission_start)
        self.mission_duration = checks.positive("mission_duration", mission_duration)
        self.dt = checks.positive("dt", dt)
        self.N = checks.integer("horizon", horizon, minimum=1)
        if self.start_depth - self.side <= 0.0:
            raise ValueError(
                f"start_depth - side must be > 0 (the ascent would leave the water), got "
                f"start_depth={self.start_depth!r}, side={self.side!r}")
        self.steps_per_leg = steps_per_leg = leg_steps(self.mission_duration, self.dt)
        self.K = 4 * steps_per_leg

        x0, d0, a = self.start_x, self.start_depth, self.side
        # Forward, ascend (depth decreases), back, descend.
        self.corners = np.array([[x0, d0], [x0 + a, d0], [x0 + a, d0 - a], [x0, d0 - a], [x0, d0]])
        s = np.arange(steps_per_leg) / steps_per_leg          # fraction along a leg, [0, 1)
        legs_xy = [self.corners[i] + s[:, None] * (self.corners[i + 1] - self.corners[i])
                   for i in range(4)]
        points = np.zeros((self.K + 1, 3))
        points[:-1, :2] = np.concatenate(legs_xy)
        points[-1, :2] = self.corners[-1]
        self.points = points                                   # theta column stays 0
        self.points.setflags(write=False)
        self._offsets = np.arange(self.N + 1)

    def corner_times(self) -> np.ndarray:
        """The times at which corners 0..4 are reached."""
        return self.mission_start + np.arange(5) * (self.mission_duration / 4.0)

    def index(self, t) -> np.ndarray | int:
        """Integer step index k(t), clipped to [0, K] (vectorised over t)."""
        k = np.floor((np.asarray(t, dtype=float) - self.mission_start) / self.dt + _GRID_TOL)
        k = np.clip(k, 0, self.K).astype(int)
        return int(k) if k.ndim == 0 else k

    def reference(self, t: float) -> np.ndarray:
        """[x, depth, theta] at t (m, m, rad)."""
        t = checks.finite("t", t)
        return self.points[self.index(t)].copy()

    def horizon(self, t: float) -> np.ndarray:
        """The references at t, t + dt, ..., t + N dt, shape (N + 1, 3)."""
        t = checks.finite("t", t, shape=())
        k = int(np.floor((float(t) - self.mission_start) / self.dt + _GRID_TOL))
        return self.points[np.clip(k + self._offsets, 0, self.K)]


class Reference(Component):
    """The square mission as a stepped component: no inputs, no hidden state.

    Outputs (contract): "x_ref" = [x, depth, theta] at t_k; "x_ref_horizon" = the (N + 1) x 3
    horizon of :meth:`SquareMission.horizon` flattened row-major
    ([x_0, d_0, th_0, x_1, d_1, th_1, ...]).
    """

    def __init__(self, mission: SquareMission | None = None, **kwargs):
        if mission is not None and kwargs:
            raise ValueError(f"give either mission or its parameters, got both: {sorted(kwargs)}")
        self.mission = mission if mission is not None else SquareMission(**kwargs)

    def output(self, t: float, inputs=None) -> Dict[str, np.ndarray]:
        h = self.mission.horizon(t)
        return {"x_ref": h[0].copy(), "x_ref_horizon": h.reshape(-1)}

    def advance(self, t: float, h: float, inputs=None) -> None:
        checks.finite("t", t, shape=())
        checks.positive("h", h)
