"""Physics options of the wave load: one choice, used by every model that computes tau_E.

The plant's load (``WaveField``), the DSWP's predicted load (and through it the FF's load
term and the NMPC's internal model, which take ``tau_pred`` as their load) are all
``components.waves.loads`` called with one :class:`Physics`, so a choice is never
half-applied. Three terms, each with the paper's form and the consistent (Fossen 2011,
ch. 10, "Models for ships, offshore structures and underwater vehicles" in a current,
here the wave particle velocity nu_p) form:

``munk``: the added-mass Coriolis and centripetal term C_A
    "absolute" (the paper, eq. `dynamic_equation`): C_A(nu) nu in the vehicle model, its
    pitch row the Munk moment (A_11 - A_33) u w of the vehicle's own velocity.
    "relative": C_A(nu_r) nu_r with nu_r = nu - nu_p, nu_p = [u_p, w_p, 0] the particle
    velocity at the vehicle centre in the body frame (an irrotational sea has no fluid
    rotation, so q_r = q). The vehicle model keeps C_A(nu) nu, and the load carries
    C_A(nu) nu - C_A(nu_r) nu_r, so that their sum is -C_A(nu_r) nu_r. A vehicle moving with
    the water (nu = nu_p) feels no Munk moment.
``drag``: the wave drag
    "absolute" (the paper, eq. `wave_forces`): D(nu_p) nu_p, the vehicle's own damping
    D(nu) nu separately. "relative": D(nu) nu - D(nu_r) nu_r, so that the vehicle's damping
    plus the load is the drag on the relative velocity (``loads`` docstring).
``wave_inertia``: the inertia of the wave load
    "paper" (eq. `wave_forces`): X_udot nudot_p,x at the centre and Z_wdot nudot_p,z
    strip-integrated into Z_E and M_E. "full": Fossen's M_A nudot_p plus the Froude-Krylov
    force rho V nudot_p (the pressure gradient of the undisturbed wave over the displaced
    volume V = B / (rho g), i.e. the displaced mass B / g = 11.7 kg of Table II): surge
    (X_udot + B/g) nudot_p,x, heave (Z_wdot + B/g) nudot_p,z per strip (the displaced
    volume taken as spread evenly along the hull, so M_E integrates it too), and the
    off-diagonal term M_udot nudot_p,x of M_A in pitch (the fluid has no angular
    acceleration, so X_qdot multiplies zero). The Froude-Krylov moment of the surge
    pressure gradient about the centre of gravity (arm z_B = 0.028 m) is left out.

tau_E is thus, under every option, what the sea adds to the calm-water model of the vehicle
(with nu_p = 0 every option gives tau_E = 0), and the FF's -tau_pred cancels exactly that.

The Vehicle's own model (``components.vehicle.dynamics``) is the same under every option:
the options live entirely in tau_E, which is why the Vehicle, FF and NMPC need no
parameter of their own. ``nu`` = [u, w, q] enters the load for the relative terms and is
held over a step (the plant, as the Vehicle holds tau_E over [t_k, t_k + h]). The predictor
evaluates its load at the estimate and gives its Jacobian d tau_E / d nu with it
(``loads.velocity_jacobian``), so that the NMPC's model carries each stage's load to the
velocity its plan predicts for that stage (``components.control.nmpc_ocp``): held over the
horizon instead, the relative correction would leave the model with the absolute Munk
moment's response to its own velocity.

Presets: "paper" = (absolute, absolute, paper), the printed equations and today's numbers;
"consistent" = (relative, relative, full). The sea is not part of a preset (``[sea]``
chooses it), so the two presets are compared on the same waves.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping

MUNK = ("absolute", "relative")
DRAG = ("absolute", "relative")
WAVE_INERTIA = ("paper", "full")
TERMS = {"munk": MUNK, "drag": DRAG, "wave_inertia": WAVE_INERTIA}


@dataclass(frozen=True)
class Physics:
    """The form of each wave-load term (module docstring)."""

    munk: str = "absolute"
    drag: str = "absolute"
    wave_inertia: str = "paper"

    def __post_init__(self):
        for name, allowed in TERMS.items():
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"physics option {name} must be one of {list(allowed)}, "
                                 f"got {value!r}")

    @property
    def needs_velocity(self) -> bool:
        """True when the load depends on the vehicle's velocity nu."""
        return self.munk == "relative" or self.drag == "relative"

    def as_dict(self) -> dict:
        return {name: getattr(self, name) for name in TERMS}


PRESETS: Mapping[str, Physics] = {
    "paper": Physics(),
    "consistent": Physics(munk="relative", drag="relative", wave_inertia="full"),
}


def resolve(preset: str = "paper", **overrides) -> Physics:
    """The preset's options with ``overrides`` (term -> form) applied; None means unset."""
    if preset not in PRESETS:
        raise ValueError(f"physics preset must be one of {list(PRESETS)}, got {preset!r}")
    unknown = set(overrides) - set(TERMS)
    if unknown:
        raise ValueError(f"unknown physics option(s) {sorted(unknown)}; valid: {list(TERMS)}")
    return replace(PRESETS[preset], **{k: v for k, v in overrides.items() if v is not None})


def from_flags(physics, relative_velocity=None, where: str = "") -> Physics:
    """``physics`` (a Physics, a preset name or None = "paper") combined with the older
    ``relative_velocity`` flag: True sets drag "relative", False or None leaves ``physics``
    as it is (False is the flag's old default, not a request for the absolute form)."""
    if physics is None:
        physics = PRESETS["paper"]
    elif isinstance(physics, str):
        physics = resolve(physics)
    elif not isinstance(physics, Physics):
        raise ValueError(f"{where}physics must be a Physics or a preset name, got {physics!r}")
    if relative_velocity is None:
        return physics
    if not isinstance(relative_velocity, bool) and type(relative_velocity).__name__ != "bool_":
        raise ValueError(f"{where}relative_velocity must be True or False, got {relative_velocity!r}")
    if relative_velocity:
        return replace(physics, drag="relative")
    return physics
