"""Process-wide caches of built CasADi objects, in one registry.

Building a CasADi Function (the vehicle's RK4 step, the EKF's Jacobians, the NMPC's NLP) is
expensive, so each model module keeps the ones it built in a module-level dict and shares them
between instances. CasADi objects must not outlive the host's C++ runtime: a pythonfmu FMU's
interpreter is finalised by the host's ``exit()``, after the C++ static destructors have run,
and destroying a CasADi object then crashes the process (docs/known-issues.md). The FMU layer
therefore empties every registered cache when its last instance is released
(:func:`components.fmi.teardown.release`).
"""
from __future__ import annotations

from typing import Dict, List

_REGISTRY: List[Dict] = []


def shared(cache: Dict) -> Dict:
    """Register a module-level cache (a dict) and return it: ``_CACHE = caches.shared({})``."""
    _REGISTRY.append(cache)
    return cache


def clear() -> int:
    """Empty every registered cache; return how many entries were dropped."""
    n = 0
    for cache in _REGISTRY:
        n += len(cache)
        cache.clear()
    return n
