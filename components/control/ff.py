"""C-PD with wave feed-forward, FF (paper, the law after eq. `PIDcontrol`).

Control law
-----------
The paper prints

    mu_FF = mu_PD + tau_max^-1 (.) ( M_A nudot_p + D(nu_p) nu_p )

with the bracket evaluated on the predicted particle kinematics at the current time. That
bracket is the predicted wave load itself: eq. `wave_forces` gives
X_E = X_udot nudot_p,x + (X_u + X_uu |nu_p,x|) nu_p,x and the same in heave, and M_E is the
strip integral of the heave load over the hull. So the feed-forward takes the DSWP's
predicted load at k = 0, tau_pred[0] = tau_E~(t_k) (``components.dswp``), as its input: one
implementation of eq. `wave_forces` (``components.waves.loads``, the model the true sea
uses), with M_E from the strip integral rather than a diagonal M_A entry.

Sign. In eq. `dynamic_equation`, M nudot + C nu + D nu + g = tau + tau_E, the wave load
stands beside the thrust tau = tau_max (.) mu (``vehicle.thrusters``). A thrust that
cancels the load is tau = -tau_E; the printed "+" would double the disturbance instead
(with Table II's positive magnitudes, a fluid moving forward pushes the vehicle forward:
X_E > 0). The law used is therefore

    mu = sat_[-1,1]( mu_PD - tau_E~(t_k) / tau_max )       (element-wise, surge/heave/pitch)

i.e. the printed law with tau_E read as the load the vehicle must resist. With no valid
preview (record not full, or the horizon outside the predictable window: input
preview_valid = 0) the feed-forward is zero and FF is exactly C-PD.

Composition. mu_PD is the output of ``CascadedPD`` (the same gains, body-frame errors and
derivative state), which saturates its own output; the sum is saturated again. When the
feedback alone saturates, the feed-forward still moves mu off the limit, which is what a
sum of two separately limited demands does; the unsaturated sum would differ only while
|mu_PD| > 1.

Why FF helps, and where it cannot
---------------------------------
With an exact preview the feed-forward removes tau_E from the vehicle's equation, leaving
the C-PD to track the reference against its own dynamics only. Its residual is
(i) the prediction error of tau_E (``benchmarks/dswp_report.py``: a few per cent of the
load's standard deviation at k = 0 with the least-squares estimator, 3-4 times more with
the paper's FFT), (ii) the pose error: the load is predicted at the estimated, not the true,
pose, (iii) saturation: when |mu_PD - tau_E~ / tau_max| > 1 the thrusters cannot deliver
the cancellation (pitch is the tight one: tau_max = 16.8 N m), and (iv) the zero-order
hold: the load is held over the step in the vehicle as in the truth, so none is lost there.

Measured (scenarios ff_W1-3 against cpd_W1-3, 300 s mission): the load preview at k = 0 is
within 2-4 % of std(tau_E) in surge and heave (5 % in pitch), yet the surge and heave loads
(std 40-70 N against X_max = 99 N, Z_max = 140 N) still drive mu into saturation 7-15 % of
the time, and that is where the remaining tracking error comes from. With the designed C-PD
gains (``components.control.cpd``, which the FF inherits) FF cuts the RMSE by 30-33 % in
surge, 16-23 % in heave and 18-21 % in pitch (with the previous, softer gains: 40-44 %,
20-40 %, 36-41 %; table in docs/choices.md). The wave moment itself is small (std ~0.2 N m):
the pitch error comes from the Munk moment of the vehicle's own velocity and the surge-pitch
added-mass coupling (``benchmarks/moment_budget.py``), which the cancelled surge and heave
loads excite less.

Ports (contract)
    inputs  "x_hat" = [x, depth, theta, u, w, q] state estimate
            "x_ref" = [x, depth, theta] reference at t_k
            "tau_pred" = [X, Z, M] predicted wave load at t_k (the DSWP's row 0)
            "preview_valid" = [1.0 or 0.0] (>= 0.5 counts as valid)
    outputs "mu"    = [surge, heave, pitch] generalised control in [-1, 1]
            "mu_ff" = [surge, heave, pitch] feed-forward part, -tau_pred / tau_max (0
                      without a valid preview), before saturation
mu depends on all four inputs at t_k (direct feedthrough). Hidden state: the C-PD's.

Lag compensation (``lag_steps``, default 0: off; ``components.control.lag``)
    The estimate is ``lag_steps`` steps old when the command computed from it acts: it
    reaches the controller ``lag_steps - 1`` steps late and the command is applied one step
    late (a Jacobi master: ``lag_steps = 2``). At ``advance(t_k)`` the FF
    computes the command for [t_{k+1}, t_{k+2}] and holds it (``output`` returns it): the
    C-PD on the estimate predicted over ``lag_steps`` steps with the vehicle's model, its own
    past commands and the load it was given for each of those steps (tau_pred; without a
    valid preview, the load that explains the last step of the estimates), with the reference
    extrapolated one step; plus the feed-forward of the
    load one step ahead, extrapolated linearly from this step's and the previous step's
    tau_pred (2 tau_k - tau_{k-1}; tau_k alone when the previous one was not valid).
"""
from __future__ import annotations

from typing import Dict

import numpy as np

from .. import checks
from ..component import Component
from ..parameters import TABLE_II, BlueROV2
from ..vehicle import thrusters
from .cpd import DERIVATIVE_DEFAULT, KD_DEFAULT, KP_DEFAULT, KV_DEFAULT, CascadedPD


class FeedForward(Component):
    """FF: C-PD plus the predicted wave load's cancellation (see the module docstring)."""

    def __init__(self, Kp=KP_DEFAULT, Kd=KD_DEFAULT, Kv=KV_DEFAULT,
                 derivative: str = DERIVATIVE_DEFAULT, dt: float = 0.1,
                 params: BlueROV2 = TABLE_II, lag_steps: int = 0):
        self.pd = CascadedPD(Kp=Kp, Kd=Kd, Kv=Kv, derivative=derivative, dt=dt, params=params,
                             lag_steps=lag_steps)
        self.lag_steps = self.pd.lag_steps
        self.params = params
        self.tau_max = thrusters.tau_max(params)

    def feed_forward(self, tau_pred: np.ndarray, preview_valid: float) -> np.ndarray:
        """-tau_pred / tau_max with a valid preview, else zeros."""
        if preview_valid >= 0.5:
            return -tau_pred / self.tau_max
        return np.zeros(3)

    def _inputs(self, inputs):
        x_hat, x_ref = checks.port(inputs, "x_hat", 6), checks.port(inputs, "x_ref", 3)
        tau_pred = checks.port(inputs, "tau_pred", 3)
        valid = float(checks.port(inputs, "preview_valid", 1)[0])
        return x_hat, x_ref, tau_pred, valid

    def output(self, t: float, inputs) -> Dict[str, np.ndarray]:
        x_hat, x_ref, tau_pred, valid = self._inputs(inputs)
        held = self.pd.held
        if held is not None:
            return {"mu": held[0], "mu_ff": held[1]}
        mu_ff = self.feed_forward(tau_pred, valid)
        mu = np.clip(self.pd.control(x_hat, x_ref) + mu_ff, -1.0, 1.0)
        return {"mu": mu, "mu_ff": mu_ff}

    def advance(self, t: float, h: float, inputs) -> None:
        x_hat, x_ref, tau_pred, valid = self._inputs(inputs)   # validate every input
        if self.pd.lag_steps == 0:
            self.pd.advance(t, h, inputs)
            return
        self.pd._check_step(h)
        lag = self.pd._lag
        ok = valid >= 0.5
        ahead = lag.ahead(tau_pred, lag.tau_prev) if ok else tau_pred
        self.pd.lag_advance(x_hat, x_ref, tau_E=tau_pred if ok else None,
                            ff_now=self.feed_forward(tau_pred, valid),
                            ff_next=self.feed_forward(ahead, valid))
        lag.tau_prev = np.array(tau_pred, dtype=float) if ok else None

    def get_state(self):
        return self.pd.get_state()

    def set_state(self, state):
        self.pd.set_state(state)
