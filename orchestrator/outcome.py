"""Did the vehicle stay under control? A verdict on a run's recorded pose, for every
controller (C-PD, FF, NMPC): the metrics put it in every run's summary (``control_lost``) and
the study report beside the statistics.

A run *lost control* when, at any communication point of the window, either

* |pitch| exceeds ``pitch_limit`` (default 90 deg: the hull is past vertical, the thrusters'
  surge and heave axes have swapped roles, and the 3-DoF model's small-attitude premises are
  gone), or
* the position error |[x, depth] - [x_ref, depth_ref]| exceeds ``position_limit`` (default
  2.5 m, half the side of the paper's 5 m square: the vehicle is no longer on the mission).

* the vehicle centre is above the still-water surface (depth < 0, a breach).

RMSE and maximum error over such a run describe a failure, not a tracking performance, so a
summary should show the flag beside them.

Events (:func:`events`, in every summary as ``events`` and ``outcome``): what happened to
the vehicle over the whole run, each with the first time it happened:

* "tumble": |pitch| > ``pitch_limit`` (90 deg). The models stay defined at any pitch (the
  wave load follows the hull points, the dynamics have no singularity in 3 DoF), so the run
  goes on and the event is recorded.
* "breach": depth < 0, the vehicle centre above the still-water surface. The wave load and
  the submerged vehicle model end there (a hull out of the water has neither the Table II
  added mass nor the buoyancy), so the run stops at that communication point, as an outcome
  with status "ok" (``observers.StopAtBreach``, ``master.RunEnded``), and its metrics cover
  the window up to that time (``metrics.window_covered``).

``outcome`` is "completed" when nothing happened, else the kind of the first event.
"""
from __future__ import annotations

import math
from typing import Any, Dict

import numpy as np

from components import checks

PITCH_LIMIT_DEG = 90.0
POSITION_LIMIT = 2.5
EVENT_KINDS = ("tumble", "breach")


def events(t, pose, pitch_limit_deg: float = PITCH_LIMIT_DEG):
    """The events of a run (module docstring) from rows ``pose`` = [x, depth, theta] at
    times ``t``: a list of {"kind", "time"} in time order (each kind at most once)."""
    t = checks.finite("t", t)
    pose = np.asarray(pose, dtype=float)
    if t.ndim != 1 or pose.shape != (t.size, 3):
        raise ValueError(f"t must be 1-D and pose of shape (len(t), 3), got shapes {t.shape}, {pose.shape}")
    limit = math.radians(checks.positive("pitch_limit_deg", pitch_limit_deg))
    out = []
    for kind, flag in (("tumble", np.abs(pose[:, 2]) > limit), ("breach", pose[:, 1] < 0.0)):
        if flag.any():
            out.append({"kind": kind, "time": float(t[int(np.argmax(flag))])})
    return sorted(out, key=lambda e: e["time"])


def loss_of_control(t, pose, reference, pitch_limit_deg: float = PITCH_LIMIT_DEG,
                    position_limit: float = POSITION_LIMIT) -> Dict[str, Any]:
    """The verdict on ``pose`` and ``reference`` = rows of [x, depth, theta] at times ``t``.

    Returns ``lost_control`` (bool), ``time`` (the first t at which a limit was exceeded, or
    None), ``reason`` ("pitch", "position", "breach" or several joined by "and", or None), the largest
    |pitch| (deg) and position error (m), and the limits used.
    """
    t = checks.finite("t", t)
    pose = checks.finite("pose", pose)
    reference = checks.finite("reference", reference)
    if t.ndim != 1 or pose.shape != (t.size, 3) or reference.shape != (t.size, 3):
        raise ValueError(f"t must be 1-D and pose, reference of shape (len(t), 3), got shapes "
                         f"{t.shape}, {pose.shape}, {reference.shape}")
    pitch_limit = math.radians(checks.positive("pitch_limit_deg", pitch_limit_deg))
    position_limit = checks.positive("position_limit", position_limit)
    pitch = np.abs(pose[:, 2])
    position = np.hypot(pose[:, 0] - reference[:, 0], pose[:, 1] - reference[:, 1])
    over_pitch = pitch > pitch_limit
    over_position = position > position_limit
    breach = pose[:, 1] < 0.0
    over = over_pitch | over_position | breach
    first = int(np.argmax(over)) if over.any() else None
    reason = None
    if first is not None:
        reason = " and ".join(name for name, flag in (("pitch", over_pitch[first]),
                                                      ("position", over_position[first]),
                                                      ("breach", breach[first])) if flag)
    return {
        "lost_control": first is not None,
        "time": None if first is None else float(t[first]),
        "reason": reason,
        "max_abs_pitch_deg": float(np.degrees(pitch.max())) if t.size else 0.0,
        "max_position_error": float(position.max()) if t.size else 0.0,
        "pitch_limit_deg": float(math.degrees(pitch_limit)),
        "position_limit": position_limit,
    }
