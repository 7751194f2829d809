"""Cascaded position-velocity PD controller, C-PD (paper eq. `PIDcontrol`).

Control law
-----------
The paper prints mu_PD = K_pv { nu - (K_p e + K_d e_dot) } with e = x_r - x_hat. Taken
literally, with positive gains, a vehicle behind its reference (e > 0) would thrust away from
it, so the equation is read as the usual cascade, the printed form with the sign of the
velocity gain absorbed (K_pv = -K_v):

    e_b   = [R(theta)^T [x_r - x, depth_r - depth], theta_r - theta]   (body-frame error)
    nu_d  = K_p e_b + K_d e_dot                                         (velocity demand)
    mu    = sat_[-1,1]( K_v (nu_d - nu) )                               (velocity loop)

all products element-wise per DoF (surge, heave, pitch). The earth-frame position error is
rotated into the body frame with ``components.frames`` (the rotation that takes a wave-frame
vector into the body frame), because nu and mu act along the body axes; the pitch error is
taken as is (wrapped to (-pi, pi]).

Derivative
----------
e_dot is the backward difference of e_b between consecutive steps:
``derivative="difference"`` (default, as the authors' public code) uses e_k - e_{k-1}, not
divided by dt, so K_d then has the units of K_p (1/s); ``"rate"`` uses (e_k - e_{k-1}) / dt
and a dimensionless K_d. The two readings are the same controller when K_d(difference) =
dt * K_d(rate). On the first step (no previous error) e_dot = 0: no derivative kick.

Gains: designed from the sampled loop's margins (``components.control.stability``)
-------------------------------------------------------------------------------------
The paper gives no gains. Each DoF is linearised about rest from the vehicle model itself
(inertia incl. added mass, linear drag, pitch restoring stiffness z_B B = 3.21 N m/rad, thrust
scaling tau_max = [98.99 N, 140 N, 16.8 N m]) and the loop is analysed as the discrete-time
system the master runs: dt = 0.1 s, zero-order hold, the controller reading the estimate of
t_k and the vehicle applying its mu over [t_k, t_{k+1}] (Gauss-Seidel: no extra delay). The
loop gain broken at mu is L(z) = K_v [(K_p + c K_d (1 - z^-1)) P_x(z) + P_v(z)]
(``stability.loop_response``).

Design rule (``stability.DESIGN_RULE``, ``stability.design_dof``): among gains with

* gain margin >= 2.5 (the thrust may be 2.5 times Table II's before the loop goes unstable),
* phase margin >= 45 deg, delay margin >= 75 ms (3/4 of a step of extra lag, for the EKF),
* closed-loop pole radius <= 0.95,

take the one that minimises the largest position (angle) response per unit load over the
wave band 0.5-1.6 rad/s (``stability.design_objective``; a search over K_p in 0.5..8,
K_d in 0..3, and K_v through the per-step velocity gain K_v tau_max dt / inertia in 0.2..1.6),
then round. In the wave band the response is about 1 / (K_v K_p tau_max), so the rule
raises the stiffness until the margins bind: the phase and gain margins bind in every DoF.

Saturation. The wave loads set what each loop needs: in surge and heave their standard
deviation (40-70 N, W1-W3) is a large part of X_max = 99 N, Z_max = 140 N, so those loops
saturate whatever the gains (4-16 % of the steps, measured) and more stiffness only helps
between saturations; in pitch the largest moment, the Munk moment of the vehicle's own
velocity (``benchmarks/moment_budget.py``: 1.2 N m RMS, peaks of 9 N m in cpd_W1), is half of
tau_max = 16.8 N m, while the previous pitch loop answered 9 N m with a stiffness of only
6.7 N m/rad (an error of 1.3 rad) and never saturated. The designed pitch loop is 2.4 times
stiffer (16.1 N m/rad); a stiffer one (e.g. K_p 5, K_d 1, K_v 0.3: 25 N m/rad) has a gain
margin of 1.5 and a phase margin of 34 deg. The pitch thrust still does not saturate in
W1-W3 (its largest |mu| is 0.46-0.71 in cpd_W1-W3), so the margins, not the authority, limit it.

"r" the closed-loop pole radius (the slowest mode decays as r^k; 2 % after ln 0.02 / ln r
steps), "GM" the gain margin, "PM" the phase margin at the crossover "w_c", "DM" the delay
margin PM / w_c, "K" the stiffness K_v K_p tau_max (N/m, N m/rad), "r Jacobi" the radius
with a one-step delay (a Jacobi master without ``lag_steps``). Derivative "difference".

=========  =====  ================  =====  ====  =====  ========  =====  =====  ========
set        DoF    Kp, Kd, Kv        r      GM    PM     w_c       DM     K      r Jacobi
=========  =====  ================  =====  ====  =====  ========  =====  =====  ========
designed   surge  4, 2.5, 1.25      0.630  2.87  45.2   9.3 r/s   85 ms  495    1.054
designed   heave  4.5, 2, 1.5       0.533  2.85  45.4   9.2 r/s   86 ms  945    1.048
designed   pitch  6, 1, 0.16        0.541  2.84  45.2   9.6 r/s   82 ms  16.1   1.062
previous   surge  2, 1, 1           0.792  3.60  61.4   6.4 r/s   168 ms 198    0.832
previous   heave  1.2, 3, 1.2       0.915  3.57  66.0   7.3 r/s   159 ms 202    0.915
previous   pitch  4, 2, 0.1         0.625  4.54  62.3   6.8 r/s   161 ms 6.7    0.866
authors    pitch  0.5, 1, 1.2       4.14   -     -      -         -      10.1   -
=========  =====  ================  =====  ====  =====  ========  =====  =====  ========

The full 3-DoF linearisation (``stability.coupled_poles``, with the surge-pitch added-mass
coupling X_qdot = 0.67 kg m) has radius 0.641 for the designed gains (0.987 read as a rate),
0.915 for the previous. The designed gains settle a small calm-water step within 2 % in
6-9 steps (tests/control/test_cpd_design.py checks the nonlinear vehicle against this).

What the designed gains give up: the margin for an uncompensated one-step delay. Under a
Jacobi master without lag compensation every DoF is unstable (r Jacobi > 1; the previous
gains stayed stable there with GM 1.4-1.6); run Jacobi with ``lag_steps = 2``
(``components.control.lag``), which restores the Gauss-Seidel loop, or with
``gains = "previous"``.

Gain sets (``GAIN_SETS``; the FMU parameter ``gains``): ``"designed"`` (the default),
``"previous"`` (the defaults until the design: surge retuned from the authors' for the
coupled loop's margin, heave the authors', pitch with the soft K_v = 0.1 that made the
authors' pitch loop stable), reproducing earlier results bit for bit, and ``"authors"``
(the authors' public code: K_p = [1.2, 1.2, 0.5], K_d = [3, 3, 1], K_v = 1.2; unstable in
pitch with Table II's pitch inertia I_y + M_qdot = 0.388 kg m^2, the velocity-loop pole near
1 - 1.2 * 16.8 / 0.388 * dt = -4.2). In the FMUs ``gains = "custom"`` (the default) takes
K_p, K_d, K_v as given (their defaults are the designed set); a set's name takes that set
and refuses explicit K values beside it.

No integral action (C-PD is a PD): the net buoyancy B - W = 2 N leaves a steady depth offset
(B - W) / (K_v K_p Z_max) = 2 / 945 = 2 mm above the reference (1 cm with the previous gains).

Under a real Jacobi master the derivative also vanishes: the controller's output is then
computed with the inputs of its last step, so e_k - e_{k-1} = 0 (measured: the loop does not
change with K_d); ``lag_steps`` restores it with the delay.

The analysis is about rest: saturation of mu (which large waves reach in surge and heave) and
the quadratic drag (which only adds damping) are not in it, nor the Munk moment
(Z_wdot - X_udot) u w, whose slope is zero at rest but not about a vehicle moving with the
waves (``benchmarks/moment_budget.py``).

:meth:`CascadedPD.poles` recomputes the per-DoF poles for any gains.
"""
from __future__ import annotations

from typing import Dict

import numpy as np

from .. import checks, frames
from ..component import Component
from ..parameters import TABLE_II, BlueROV2
from .lag import LagPredictor, lag_steps as _lag_steps
from .stability import DERIVATIVES

# Gain sets (module docstring). "designed" (the default) from the design rule of
# ``stability.DESIGN_RULE``; "previous" the defaults before it (surge retuned, heave as the
# authors', pitch retuned with a soft K_v), kept so that earlier results can be reproduced;
# "authors" the authors' public code (unstable in pitch with Table II).
GAIN_SETS = {
    "designed": {"Kp": (4.0, 4.5, 6.0), "Kd": (2.5, 2.0, 1.0), "Kv": (1.25, 1.5, 0.16)},
    "previous": {"Kp": (2.0, 1.2, 4.0), "Kd": (1.0, 3.0, 2.0), "Kv": (1.0, 1.2, 0.1)},
    "authors": {"Kp": (1.2, 1.2, 0.5), "Kd": (3.0, 3.0, 1.0), "Kv": (1.2, 1.2, 1.2)},
}
GAINS_DEFAULT = "designed"
KP_DEFAULT = GAIN_SETS[GAINS_DEFAULT]["Kp"]    # 1/s: velocity demand per unit error
KD_DEFAULT = GAIN_SETS[GAINS_DEFAULT]["Kd"]    # velocity demand per unit of e_k - e_{k-1} ("difference")
KV_DEFAULT = GAIN_SETS[GAINS_DEFAULT]["Kv"]    # mu per m/s (surge, heave), per rad/s (pitch)
AUTHORS_GAINS = GAIN_SETS["authors"]
PREVIOUS_GAINS = GAIN_SETS["previous"]


def gain_set(name: str) -> dict:
    """The named gain set {"Kp": ..., "Kd": ..., "Kv": ...} (``GAIN_SETS``)."""
    if name not in GAIN_SETS:
        raise ValueError(f"gains must be one of {tuple(GAIN_SETS)}, got {name!r}")
    return {k: tuple(v) for k, v in GAIN_SETS[name].items()}


def resolve_gains(gains: str, Kp, Kd, Kv) -> dict:
    """The gains an FMU runs with: ``gains = "custom"`` takes Kp, Kd, Kv as given; a set's
    name takes that set, and then Kp, Kd, Kv must be left at their defaults (the designed
    set), so that a scenario never silently mixes a named set with explicit values."""
    if gains == "custom":
        return {"Kp": Kp, "Kd": Kd, "Kv": Kv}
    chosen = gain_set(gains)
    for key, value, default in (("Kp", Kp, KP_DEFAULT), ("Kd", Kd, KD_DEFAULT), ("Kv", Kv, KV_DEFAULT)):
        if tuple(float(x) for x in np.asarray(value, dtype=float).reshape(-1)) != tuple(default):
            raise ValueError(f"gains = {gains!r} names a set, so {key} must be left at its default "
                             f"{list(default)!r}, got {np.asarray(value).tolist()!r} (use gains = 'custom' "
                             f"to give explicit values)")
    return chosen


DERIVATIVE_DEFAULT = "difference"


class CascadedPD(Component):
    """C-PD of paper eq. `PIDcontrol` (sign convention and gains: module docstring).

    Ports (contract)
        inputs  "x_hat" = [x, depth, theta, u, w, q] state estimate
                "x_ref" = [x, depth, theta] reference at t_k
        outputs "mu"    = [surge, heave, pitch] generalised control in [-1, 1]
    mu at t_k depends on both inputs at t_k (direct feedthrough). Hidden state: the
    body-frame error of the previous step and whether there is one.

    ``lag_steps`` (default 0: off) compensates a known exchange lag
    (``components.control.lag``): the estimate is ``lag_steps`` steps old when the command
    computed from it starts to act, i.e. it reaches the controller ``lag_steps - 1`` steps
    late and the command is applied one step late, as under a Jacobi master (there
    ``lag_steps = 2``: the estimate of y_{k-2} behind the command over [t_k, t_{k+1}]). The
    controller then computes, at ``advance(t_k)``, the command for [t_{k+1}, t_{k+2}] from
    the estimate predicted over ``lag_steps`` steps with the vehicle's model, its own past
    commands and the load that explains the last step of the estimates, and the reference
    extrapolated one step; ``output`` returns that held command (the plain law before the
    first step). Hidden state then also holds the command history, the held command, the
    previous estimate, load estimate and reference.
    """

    def __init__(self, Kp=KP_DEFAULT, Kd=KD_DEFAULT, Kv=KV_DEFAULT,
                 derivative: str = DERIVATIVE_DEFAULT, dt: float = 0.1,
                 params: BlueROV2 = TABLE_II, lag_steps: int = 0):
        self.Kp = checks.finite("Kp", Kp, shape=(3,)).copy()
        self.Kd = checks.finite("Kd", Kd, shape=(3,)).copy()
        self.Kv = checks.finite("Kv", Kv, shape=(3,)).copy()
        for name, gains in (("Kp", self.Kp), ("Kd", self.Kd), ("Kv", self.Kv)):
            if np.any(gains < 0.0):
                raise ValueError(f"{name} must be >= 0, got {gains.tolist()!r}")
        if derivative not in DERIVATIVES:
            raise ValueError(f"derivative must be one of {DERIVATIVES}, got {derivative!r}")
        self.derivative = derivative
        self.dt = checks.positive("dt", dt)
        if not isinstance(params, BlueROV2):
            raise ValueError(f"params must be a BlueROV2, got {params!r}")
        self.params = params
        self._Kd_eff = self.Kd if derivative == "difference" else self.Kd / self.dt
        self._e_prev = np.zeros(3)
        self._has_prev = False
        self.lag_steps = _lag_steps(lag_steps)
        self._lag = LagPredictor(self.lag_steps, self.dt, params) if self.lag_steps else None
        self._pending = None    # lag mode: (mu, e_b, mu_ff) of the command held for the next step

    # -- the law ---------------------------------------------------------------------------
    @staticmethod
    def body_error(x_hat: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """e_b: the earth-frame error [x_r - x, depth_r - depth] in the body frame, and the
        pitch error wrapped to (-pi, pi]."""
        e_x = x_ref[0] - x_hat[0]
        e_depth = x_ref[1] - x_hat[1]
        theta = x_hat[2]
        # frames rotates a wave-frame vector (z up) into the body frame (z down).
        e_u, e_w = frames.wave_velocity_to_body(e_x, frames.depth_to_z(e_depth), theta)
        e_theta = -((x_hat[2] - x_ref[2] + np.pi) % (2.0 * np.pi) - np.pi)
        return np.array([e_u, e_w, e_theta])

    def _inputs(self, inputs):
        return checks.port(inputs, "x_hat", 6), checks.port(inputs, "x_ref", 3)

    def control(self, x_hat: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """mu from the estimate and the reference, given the stored previous error."""
        e = self.body_error(x_hat, x_ref)
        e_dot = (e - self._e_prev) if self._has_prev else np.zeros(3)
        nu_d = self.Kp * e + self._Kd_eff * e_dot
        return np.clip(self.Kv * (nu_d - x_hat[3:]), -1.0, 1.0)

    # -- Component -------------------------------------------------------------------------
    def output(self, t: float, inputs) -> Dict[str, np.ndarray]:
        x_hat, x_ref = self._inputs(inputs)
        if self._pending is not None:
            return {"mu": self._pending[0].copy()}
        return {"mu": self.control(x_hat, x_ref)}

    def _check_step(self, h: float) -> None:
        h = checks.positive("h", h)
        if abs(h - self.dt) > 1e-9 * self.dt:
            raise ValueError(f"h must equal the controller's dt = {self.dt!r}, got {h!r}")

    def advance(self, t: float, h: float, inputs) -> None:
        self._check_step(h)
        x_hat, x_ref = self._inputs(inputs)
        if self._lag is not None:
            self.lag_advance(x_hat, x_ref)
            return
        self._e_prev = self.body_error(x_hat, x_ref)
        self._has_prev = True

    # -- lag compensation (components.control.lag) -----------------------------------------
    @property
    def held(self):
        """Lag mode: (mu, mu_ff) of the command held for the next step, or None."""
        return None if self._pending is None else (self._pending[0].copy(), self._pending[2].copy())

    def lag_advance(self, x_hat, x_ref, tau_E=None, ff_now=None, ff_next=None) -> None:
        """Lag mode, at advance(t_k): record the command applied over [t_k, t_{k+1}] (the held
        one; before the first step the plain law on these inputs, plus ``ff_now``) with the
        load ``tau_E`` predicted for that step, then compute and hold the command for
        [t_{k+1}, t_{k+2}]: the law on the estimate predicted over the lag and the reference
        one step ahead, plus ``ff_next`` (the FF's feed-forward; zero for the C-PD). Without a
        known load (``tau_E`` None) the prediction estimates the unknown one from the
        estimates (``LagPredictor.unknown_load``)."""
        lag = self._lag
        zero = np.zeros(3)
        if self._pending is None:
            e_now = self.body_error(x_hat, x_ref)
            mu_now = self.control(x_hat, x_ref)
            if ff_now is not None:
                mu_now = np.clip(mu_now + ff_now, -1.0, 1.0)
        else:
            mu_now, e_now, _ = self._pending
        lag.push(mu_now, zero if tau_E is None else tau_E)
        self._e_prev, self._has_prev = e_now, True
        x_pred = lag.predict(x_hat, observe=tau_E is None)
        r_next = lag.ahead(x_ref, lag.ref_prev)
        lag.ref_prev = np.array(x_ref, dtype=float)
        e_next = self.body_error(x_pred, r_next)
        mu_next = self.control(x_pred, r_next)
        if ff_next is not None:
            mu_next = np.clip(mu_next + ff_next, -1.0, 1.0)
        self._pending = (mu_next, e_next, zero if ff_next is None else np.array(ff_next, dtype=float))

    def get_state(self):
        state = {"e_prev": self._e_prev.tolist(), "has_prev": bool(self._has_prev)}
        if self._lag is not None:
            pending = None if self._pending is None else [v.tolist() for v in self._pending]
            state["lag"] = {"predictor": self._lag.get_state(), "pending": pending}
        return state

    def set_state(self, state):
        try:
            e_prev, has_prev = state["e_prev"], state["has_prev"]
        except (KeyError, TypeError):
            raise ValueError(
                f"CascadedPD state must have keys 'e_prev' and 'has_prev', got {state!r}") from None
        if not isinstance(has_prev, (bool, int)) or has_prev not in (0, 1):
            raise ValueError(f"state.has_prev must be a bool, got {has_prev!r}")
        if (self._lag is not None) != ("lag" in state):
            raise ValueError(f"CascadedPD state must {'' if self._lag is not None else 'not '}have the key "
                             f"'lag' (lag_steps = {self.lag_steps}), got {state!r}")
        pending = None
        if self._lag is not None:
            lag_state = state["lag"]
            if not isinstance(lag_state, dict) or set(lag_state) != {"predictor", "pending"}:
                raise ValueError(f"state.lag must have the keys 'predictor' and 'pending', got {lag_state!r}")
            if lag_state["pending"] is not None:
                rows = checks.finite("state.lag.pending", lag_state["pending"], shape=(3, 3))
                pending = tuple(row.copy() for row in rows)
            self._lag.set_state(lag_state["predictor"])
        self._e_prev = checks.finite("state.e_prev", e_prev, shape=(3,)).copy()
        self._has_prev = bool(has_prev)
        self._pending = pending

    # -- analysis --------------------------------------------------------------------------
    def poles(self, delay: int = 0) -> Dict[str, np.ndarray]:
        """Per-DoF discrete closed-loop poles of these gains about rest
        (``stability.cpd_poles``, the vehicle model's own linearisation)."""
        from .stability import cpd_poles
        return cpd_poles(self.Kp, self.Kd, self.Kv, self.dt, self.derivative, self.params, delay)
