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
    acceleration, so X_qdot multiplies zero). Where the Froude-Krylov force acts:
    ``froude_krylov_moment`` below.

Three finer terms, each off in "paper" and "consistent" (today's numbers) and on in "full":

``strip_velocity``: the velocity of a strip in the relative drag (needs drag "relative")
    "centre": every strip moves with the centre's (u, w). "rigid": a strip at body x' moves
    as a point of the rigid hull, heave velocity w - q x' (omega x r with omega = [0, q, 0],
    r = [x', 0, 0]), so its relative heave velocity is w - q x' - nu_p,z(x'). The load keeps
    its form "what the sea adds to the calm-water model" per strip,
    D(w - q x')(w - q x') - D(w - q x' - nu_p,z)(w - q x' - nu_p,z): zero without waves, so
    the vehicle's own pitch damping (M_q, M_qq: the hull rotating in still water) is not
    counted twice; only the quadratic drag makes it differ from "centre" (the linear part
    of a difference of two linear drags does not depend on the vehicle's velocity).
``fluid_acceleration``: the fluid acceleration in the added-mass term
    "earth": R_y(theta)^T (du_p/dt, dw_p/dt), the earth-frame local acceleration rotated
    into the body frame. "body": the rate of change of the body-frame components
    nu_p = R_y(theta)^T [u_p, w_p] as the frame turns at q, which is what the paper's
    nudot_p literally is and what Fossen's relative-velocity equations use beside
    C_A(nu_r) nu_r: d/dt (R^T v_p) = R^T dv_p/dt - omega x nu_p, i.e.
    nudot_p,x - q nu_p,z and nudot_p,z + q nu_p,x, multiplied by M_A (X_udot in surge,
    Z_wdot per strip in heave and M_E, M_udot in pitch when wave_inertia is "full"). The
    Froude-Krylov force keeps R^T dv_p/dt: it is the undisturbed pressure gradient, an
    earth-frame vector, and a neutrally buoyant body carried by the water (nu = nu_p) must
    feel rho V times the fluid's own acceleration and no added-mass force (tested).
``froude_krylov_moment``: where the Froude-Krylov force acts (needs wave_inertia "full")
    "none": at the centre of gravity (no moment of the surge force). "buoyancy": at the
    centre of buoyancy, z_B = 0.028 m above it, which adds the moment
    -z_B (B/g) nudot_p,x (r x F with r = [0, 0, -z_B] in the z-down body frame: a forward
    pressure gradient above the centre of gravity pitches the nose down). The heave force is
    already spread along the hull in M_E.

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
"consistent" = (relative, relative, full); "full" = consistent plus strip_velocity "rigid",
fluid_acceleration "body" and froude_krylov_moment "buoyancy". The sea is not part of a
preset (``[sea]`` chooses it), so the presets are compared on the same waves.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping

MUNK = ("absolute", "relative")
DRAG = ("absolute", "relative")
WAVE_INERTIA = ("paper", "full")
STRIP_VELOCITY = ("centre", "rigid")
FLUID_ACCELERATION = ("earth", "body")
FROUDE_KRYLOV_MOMENT = ("none", "buoyancy")
TERMS = {"munk": MUNK, "drag": DRAG, "wave_inertia": WAVE_INERTIA,
         "strip_velocity": STRIP_VELOCITY, "fluid_acceleration": FLUID_ACCELERATION,
         "froude_krylov_moment": FROUDE_KRYLOV_MOMENT}
# What each term is, in one line (the FMU parameters' descriptions).
DESCRIPTIONS = {
    "munk": "added-mass Coriolis C_A on the absolute velocity nu (the paper) or on "
            "nu_r = nu - nu_p (Fossen 2011 ch. 10)",
    "drag": "wave drag on the absolute particle velocity nu_p (the paper) or the drag on "
            "nu_r = nu - nu_p",
    "wave_inertia": "wave inertia: the paper's X_udot, Z_wdot terms, or full M_A nudot_p plus "
                    "Froude-Krylov (B/g) nudot_p",
    "strip_velocity": "a strip's velocity in the relative drag: the centre's (u, w), or the "
                      "rigid hull's w - q x'",
    "fluid_acceleration": "fluid acceleration in the added-mass term: earth-frame, rotated, or "
                          "the rate of the body-frame nu_p (adds -q x nu_p)",
    "froude_krylov_moment": "Froude-Krylov force at the centre of gravity (no moment), or at "
                            "the centre of buoyancy (moment -z_B (B/g) nudot_p,x)",
}
# A term that only exists with another term's form: term -> (form, needed term, needed form).
REQUIRES = {"strip_velocity": ("rigid", "drag", "relative"),
            "froude_krylov_moment": ("buoyancy", "wave_inertia", "full")}


@dataclass(frozen=True)
class Physics:
    """The form of each wave-load term (module docstring)."""

    munk: str = "absolute"
    drag: str = "absolute"
    wave_inertia: str = "paper"
    strip_velocity: str = "centre"
    fluid_acceleration: str = "earth"
    froude_krylov_moment: str = "none"

    def __post_init__(self):
        for name, allowed in TERMS.items():
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"physics option {name} must be one of {list(allowed)}, "
                                 f"got {value!r}")
        for name, (form, needed, needed_form) in REQUIRES.items():
            if getattr(self, name) == form and getattr(self, needed) != needed_form:
                raise ValueError(f"physics option {name} = {form!r} needs {needed} = "
                                 f"{needed_form!r}, got {needed} = {getattr(self, needed)!r}")

    @property
    def needs_velocity(self) -> bool:
        """True when the load depends on the vehicle's velocity nu."""
        return (self.munk == "relative" or self.drag == "relative"
                or self.fluid_acceleration == "body")

    def as_dict(self) -> dict:
        return {name: getattr(self, name) for name in TERMS}


PRESETS: Mapping[str, Physics] = {
    "paper": Physics(),
    "consistent": Physics(munk="relative", drag="relative", wave_inertia="full"),
    "full": Physics(munk="relative", drag="relative", wave_inertia="full", strip_velocity="rigid",
                    fluid_acceleration="body", froude_krylov_moment="buoyancy"),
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
