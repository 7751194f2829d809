"""Table II (``components.parameters.BlueROV2``) as FMU parameters ``rov.<field>``, so that
every FMU that uses the vehicle's coefficients exposes them with the paper's values as start
values and units."""
from __future__ import annotations

from dataclasses import fields
from typing import Any, Dict, Tuple

from .adapter import Param
from ..parameters import TABLE_II, BlueROV2

UNIT = {
    "W": ("N", "weight"), "B": ("N", "buoyancy"), "I_y": ("kg.m2", "rigid-body pitch inertia"),
    "X_udot": ("kg", "surge added mass"), "Z_wdot": ("kg", "heave added mass"),
    "M_qdot": ("kg.m2", "pitch added inertia"), "X_qdot": ("kg.m", "surge-pitch added-mass coupling (= M_udot)"),
    "X_u": ("kg/s", "linear surge drag"), "Z_w": ("kg/s", "linear heave drag"),
    "M_q": ("kg.m2/s", "linear pitch drag"), "X_uu": ("N.s2/m2", "quadratic surge drag"),
    "Z_ww": ("N.s2/m2", "quadratic heave drag"), "M_qq": ("N.m.s2", "quadratic pitch drag"),
    "z_B": ("m", "centre of buoyancy above the centre of gravity"), "T_max": ("N", "maximum thrust per thruster"),
    "alpha_deg": ("deg", "horizontal thruster offset angle"), "length": ("m", "hull length (for M_E)"),
    "g": ("m/s2", "gravitational acceleration"),
}


def rov_params() -> Tuple[Param, ...]:
    """One FMU parameter per Table II entry, named ``rov.<field>``."""
    out = []
    for f in fields(BlueROV2):
        unit, what = UNIT[f.name]
        out.append(Param(f"rov.{f.name}", getattr(TABLE_II, f.name), unit, f"Table II: {what}"))
    return tuple(out)


def rov_from(values: Dict[str, Any]) -> BlueROV2:
    """The :class:`BlueROV2` described by the ``rov.*`` entries of a parameter-value dict."""
    return BlueROV2(**{f.name: float(values[f"rov.{f.name}"]) for f in fields(BlueROV2)})


def physics_params() -> Tuple[Param, ...]:
    """The physics options of the wave load (``components.waves.physics``) as FMU
    parameters, on every FMU that computes a wave load (WaveField and DSWP); a scenario
    sets them together through ``[physics]`` (``orchestrator.scenario``)."""
    from ..waves import physics
    default = physics.PRESETS["paper"]
    return tuple(Param(name, getattr(default, name),
                       description=f"{physics.DESCRIPTIONS[name]}: {' or '.join(allowed)}", choices=allowed)
                 for name, allowed in physics.TERMS.items())


def physics_from(values: Dict[str, Any]) -> Dict[str, str]:
    """The physics keyword arguments from a parameter-value dict."""
    from ..waves import physics
    return {name: values[name] for name in physics.TERMS}
