"""Input validation shared by every model: each failure is a ValueError naming the
parameter and the offending value."""
from __future__ import annotations

import numpy as np

_isfinite = np.isfinite
_all = np.logical_and.reduce


def finite(name: str, value, shape: tuple | None = None) -> np.ndarray:
    """Return ``value`` as a float array; raise if it is non-finite or of the wrong shape."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        arr = value
    else:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be numeric, got {value!r}") from None
    if shape is not None and arr.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got shape {arr.shape}: {value!r}")
    # Called on every port every step: the ufunc reduction directly, without np.all's wrapper.
    if not _all(_isfinite(arr), axis=None):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def positive(name: str, value) -> float:
    """Return ``value`` as a float; raise unless it is finite and > 0."""
    v = finite(name, value)
    if v.ndim != 0:
        raise ValueError(f"{name} must be a scalar, got {value!r}")
    if not v > 0.0:
        raise ValueError(f"{name} must be > 0, got {float(v)!r}")
    return float(v)


def non_negative(name: str, value) -> float:
    """Return ``value`` as a float; raise unless it is finite and >= 0."""
    v = finite(name, value)
    if v.ndim != 0:
        raise ValueError(f"{name} must be a scalar, got {value!r}")
    if not v >= 0.0:
        raise ValueError(f"{name} must be >= 0, got {float(v)!r}")
    return float(v)


def integer(name: str, value, minimum: int | None = None, maximum: int | None = None) -> int:
    """Return ``value`` as an int; raise if it is not integral, below ``minimum`` or above
    ``maximum`` (the bounds of :mod:`components.limits`)."""
    try:
        iv = int(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if iv != value:
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if minimum is not None and iv < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {iv!r}")
    if maximum is not None and iv > maximum:
        raise ValueError(f"{name} must be <= {maximum} (components/limits.py), got {iv!r}")
    return iv


def port(inputs, name: str, size: int, required: bool = True) -> np.ndarray:
    """Input port ``name`` of a component's ``inputs`` as a finite float array of ``size``
    elements. A missing port raises, or reads as zeros (an unconnected FMU input's start
    value) when not ``required``."""
    try:
        value = inputs[name]
    except (KeyError, TypeError):
        if required:
            raise ValueError(f"input port {name!r} is missing") from None
        return np.zeros(size)
    return finite(name, np.ravel(np.asarray(value, dtype=float)), shape=(size,))
