"""The scenario's ``[mission]``: where and when the square inspection mission is flown (paper,
Section "Scenario Configuration"), one section for the three FMUs that must agree on it.

::

    [mission]
    depth = 8.0          # m: depth of the start and end point, the square's lower side
    start_x = 50.0       # m: x of the start and end point (wave frame: the buoy at x = 0)
    side = 5.0           # m: the square's side (forward, up, back, down)
    leg_duration = 75.0  # s: the time of one side, a whole number of steps

Every key is optional; the defaults are the paper's mission, (x, depth) = (50, 8) m, a 5 m
square flown in 4 x 75 = 300 s from ``experiment.warmup``. The mission sets, together, the
vehicle's initial state (``x0.x``, ``x0.depth`` of the Vehicle), the EKF's initial estimate
(the EKF's ``x0.x``, ``x0.depth``) and the Reference's square (``start_x``, ``start_depth``,
``side``, ``mission_duration`` = 4 ``leg_duration``): the vehicle starts at rest at the
mission's start point, as the paper's does. An instance's own ``parameters`` may still set
one of these, but a start pose that contradicts another FMU's is refused, naming both values
(:func:`check_start_pose`): a vehicle started away from its estimate or from the mission is
never an accident of one FMU's parameters.

Distance from the buoy: the buoy is at x = 0 (``buoy_x`` of the WaveField and the DSWP), so
``start_x`` is the mission's distance down-wave of the buoy, the paper's x_P = 50 m.
``[geometry] buoy_distance``, the older name of the same distance, is still accepted: alone it
sets ``start_x``; given with ``start_x`` the two must be equal.

Duration: the mission lasts 4 ``leg_duration`` from ``experiment.warmup`` whatever the
experiment's ``stop``: a ``stop`` before the mission's end cuts the run (the metrics cover the
part flown, and the summary's notes say how much), it never squeezes the square into a
shorter time; after the end the reference holds the end point. Refused, before any FMU is
loaded: a mission that does not fit, i.e. a top side above the surface (``depth - side``
<= 0), a start point at or below the seabed (``depth`` >= ``geometry.water_depth``), a leg
that is not a whole number of steps, or no part of the mission inside the run
(``experiment.warmup`` = ``stop``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from . import keys

# The paper's mission (Section "Scenario Configuration"): start and end at (50, -8) m, z up,
# a 5 m square, the last 300 s of the 600 s run (declared in orchestrator.keys).
DEFAULTS = {k.name: k.default for k in keys.SCENARIO_KEYS if k.section == "mission"}
KEYS = tuple(DEFAULTS)
# Relative tolerance within which leg_duration / step counts as a whole number.
_WHOLE_TOL = 1e-9

# The start pose's parameters on each FMU, per pose component: the Vehicle's initial state
# and the EKF's initial estimate (x0.*), the Reference's start point (start_*).
POSE_PARAMETERS = {"x": ("x0.x", "start_x"), "depth": ("x0.depth", "start_depth"), "theta": ("x0.theta",)}


class MissionError(ValueError):
    """A [mission] that cannot be flown (the scenario layer raises it as a ScenarioError)."""


@dataclass(frozen=True)
class Mission:
    depth: float
    start_x: float
    side: float
    leg_duration: float

    @property
    def duration(self) -> float:
        """The four legs' time: the Reference's ``mission_duration``."""
        return 4.0 * self.leg_duration


def resolve(mission: Mapping[str, Any], geometry: Mapping[str, Any]) -> Mission:
    """The :class:`Mission` of a scenario's ``[mission]`` and ``[geometry]`` tables (each key
    already checked by its declaration: a finite number, > 0 where declared so), with the
    defaults and the checks between keys."""
    values = {k: float(mission.get(k, DEFAULTS[k])) for k in KEYS}
    if "buoy_distance" in geometry:
        distance = float(geometry["buoy_distance"])
        if "start_x" in mission and float(mission["start_x"]) != distance:
            raise MissionError(
                f"mission.start_x = {mission['start_x']!r} contradicts geometry.buoy_distance = {distance!r}: both "
                f"are the mission's distance down-wave of the buoy (at x = 0); give one of them")
        values["start_x"] = distance
    m = Mission(**values)
    if m.depth - m.side <= 0.0:
        raise MissionError(f"the mission does not fit under the surface: its top side is at depth mission.depth - "
                           f"mission.side = {m.depth!r} - {m.side!r} = {m.depth - m.side!r} m (it must be > 0)")
    water = geometry.get("water_depth")
    if water is not None and m.depth >= float(water):
        raise MissionError(f"the mission does not fit above the seabed: mission.depth = {m.depth!r} m, "
                           f"geometry.water_depth = {float(water)!r} m")
    return m


def coverage_note(m: Mission, warmup: float, stop: float) -> Optional[str]:
    """The summary's note when the run ends before the mission does (a cut run)."""
    end = warmup + m.duration
    if stop >= end - 1e-9 * max(1.0, abs(end)):
        return None
    flown = stop - warmup
    legs = flown / m.leg_duration
    return (f"mission: the run ends at t = {stop:.10g} s, {flown:.10g} s into the {m.duration:.10g} s mission "
            f"({legs:.3g} of its 4 legs); the metrics cover that part (the square is not rescaled: the whole "
            f"mission needs experiment.stop = {end:.10g} s)")


def check_start_pose(values: Sequence[Tuple[str, str, float, str]]) -> None:
    """Refuse start poses that disagree between FMUs. ``values`` are (instance, parameter,
    value, where the value comes from) for every pose parameter (:data:`POSE_PARAMETERS`) of
    every instance: the instance's own ``parameters``, a binding (``mission.depth``) or its
    declared default. Per pose component every value must be the same; the error names two
    that differ, an instance's own first."""
    for part, names in POSE_PARAMETERS.items():
        seen = [v for v in values if v[1] in names]
        own = [v for v in seen if v[3].startswith("fmus.")]
        for a in own + [v for v in seen if v not in own]:
            b = next((v for v in seen if v[2] != a[2]), None)
            if b is not None:
                fix = {"x": "mission.start_x", "depth": "mission.depth"}.get(part)
                raise MissionError(
                    f"start pose ({part}): {a[3]} = {a[2]!r} contradicts {b[3]} = {b[2]!r}: the vehicle, its estimate "
                    f"(EKF) and the mission start from one pose"
                    + (f"; set it once with {fix} and leave {' and '.join(names)} of the instances unset" if fix else
                       f"; leave {names[0]} of the instances unset, or set it alike on every one"))


def notes(m: Optional[Mission], warmup: float, stop: float) -> List[str]:
    note = coverage_note(m, warmup, stop) if m is not None else None
    return [note] if note else []


def summary(m: Mission, warmup: float) -> Dict[str, Any]:
    """The mission as the summary records it."""
    return {"depth": m.depth, "start_x": m.start_x, "side": m.side, "leg_duration": m.leg_duration,
            "start": warmup, "end": warmup + m.duration}
