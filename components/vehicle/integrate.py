"""Fixed-step fourth-order Runge-Kutta over one communication step (paper, after eq.
`nmpc_ode`: x_{k+1} = F(x_k, mu_k) by RK4).

The inputs are held over the step (zero-order hold, docs/architecture.md "Sampling"); the step h is
split into ``n_sub`` equal sub-steps. The same function builds a numeric step (numpy arrays)
and a symbolic one (CasADi SX/MX: the EKF's transition and its Jacobian, the NMPC's shooting
constraints): it uses only +, * and calls of ``f``.
"""
from __future__ import annotations


class IntegrationError(RuntimeError):
    """The state became non-finite during integration (the model blew up)."""


def rk4_step(f, x, h, n_sub, *args):
    """Advance ``x`` by ``h`` with ``n_sub`` classical RK4 sub-steps of ``x_dot = f(x, *args)``.

    ``args`` (e.g. tau, tau_E) are held constant over the whole step. ``h`` may be a number
    or a CasADi symbol; ``n_sub`` is a positive integer.
    """
    n_sub = int(n_sub)
    if n_sub < 1:
        raise ValueError(f"n_sub must be >= 1, got {n_sub!r}")
    dt = h / n_sub
    half = dt / 2.0
    sixth = dt / 6.0
    for _ in range(n_sub):
        k1 = f(x, *args)
        k2 = f(x + half * k1, *args)
        k3 = f(x + half * k2, *args)
        k4 = f(x + dt * k3, *args)
        x = x + sixth * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x

