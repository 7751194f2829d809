"""The discrete-time component interface every model offers to the master and to its FMU.

A component is stepped at communication points t_k = t_0 + k h (docs/architecture.md, "Time" and
"Sampling"):

* ``output(t, inputs)`` gives the outputs at t_k from the internal state at t_k and the
  inputs at t_k (a component whose outputs do not depend on its inputs ignores them). It has
  no side effects: calling it twice gives the same answer.
* ``advance(t, h, inputs)`` moves the internal state from t_k to t_k + h with the inputs
  held over the step (zero-order hold).
* ``get_state()`` / ``set_state(state)`` capture and restore *all* hidden state as plain
  JSON-serialisable data (lists, floats, ints, strings), so that a restored component
  continues bit-identically.

Inputs and outputs are dicts from a port name to a 1-D float array (a scalar port is an
array of length 1). The FMU adapter (``components.fmi.adapter``) maps each array element to
one FMI scalar variable; the in-process loop calls these methods directly.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Dict, Mapping

import numpy as np

Ports = Mapping[str, np.ndarray]


class Component(ABC):
    """Base class of the plain-Python models stepped by the master."""

    @abstractmethod
    def output(self, t: float, inputs: Ports) -> Dict[str, np.ndarray]:
        """Outputs at time t given the inputs at time t."""

    @abstractmethod
    def advance(self, t: float, h: float, inputs: Ports) -> None:
        """Advance the internal state over [t, t + h] with inputs held."""

    def get_state(self) -> Dict[str, Any]:
        """All hidden state as JSON-serialisable data (default: no hidden state)."""
        return {}

    def set_state(self, state: Dict[str, Any]) -> None:
        """Restore what :meth:`get_state` returned."""
        if state:
            raise ValueError(f"{type(self).__name__} has no hidden state, got {sorted(state)}")
