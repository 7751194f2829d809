"""C-PD FMU group: the FMU contract on an estimate closing in on the reference."""
import numpy as np

from .contract import FmuContract
from .harness import FmuCase


def estimate_and_reference(k, t):
    return {"x_hat.x": 49.0 + 0.05 * k, "x_hat.depth": 8.5 - 0.02 * k, "x_hat.theta": 0.1 * np.sin(0.4 * k),
            "x_hat.u": 0.05, "x_hat.w": -0.02, "x_hat.q": 0.01,
            "x_ref.x": 50.0 + 0.01 * k, "x_ref.depth": 8.0, "x_ref.theta": 0.0}


class TestCpdFmu(FmuContract):
    case = FmuCase("CPD", inputs=estimate_and_reference, n_steps=30)
    other_params = {"Kp.surge": 1.2, "derivative": "rate"}


class TestCpdFmuLagCompensated(FmuContract):
    """The same contract with the Jacobi lag compensation on (components.control.lag): the
    held command, the command history and the previous estimate are FMU state too."""
    case = FmuCase("CPD", params={"lag_steps": 2}, inputs=estimate_and_reference, n_steps=30)
    other_params = {"lag_steps": 1}
