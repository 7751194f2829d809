"""FF FMU group: the FMU contract with the preview switching on mid-case."""
import numpy as np

from .contract import FmuContract
from .harness import FmuCase


def estimate_reference_and_preview(k, t):
    return {"x_hat.x": 49.0 + 0.05 * k, "x_hat.depth": 8.5 - 0.02 * k, "x_hat.theta": 0.1 * np.sin(0.4 * k),
            "x_hat.u": 0.05, "x_hat.w": -0.02, "x_hat.q": 0.01,
            "x_ref.x": 50.0 + 0.01 * k, "x_ref.depth": 8.0, "x_ref.theta": 0.0,
            "tau_pred.X": 30.0 * np.sin(0.3 * k), "tau_pred.Z": -40.0 * np.cos(0.3 * k),
            "tau_pred.M": 0.5 * np.sin(0.3 * k + 1.0), "preview_valid": float(k >= 10)}


class TestFfFmu(FmuContract):
    case = FmuCase("FF", inputs=estimate_reference_and_preview, n_steps=30)
    other_params = {"Kp.surge": 1.2, "derivative": "rate"}


class TestFfFmuLagCompensated(FmuContract):
    """The contract with the Jacobi lag compensation on (the preview switches on mid-case)."""
    case = FmuCase("FF", params={"lag_steps": 2}, inputs=estimate_reference_and_preview, n_steps=30)
    other_params = {"lag_steps": 1}
