"""DSWP FMU group: the FMU contract on a short record (it fills within the case, so the
prediction, the window and the stored components are all exercised)."""
import numpy as np

from .contract import FmuContract
from .harness import FmuCase


def buoy_and_estimate(k, t):
    zeta = 0.8 * np.cos(2 * np.pi * 0.5 * t - 0.3) + 0.3 * np.cos(2 * np.pi * 1.0 * t + 1.1)
    return {"zeta_buoy.value": zeta, "x_hat.x": 50.0 + 0.01 * k, "x_hat.depth": 3.0 - 0.01 * k,
            "x_hat.theta": 0.02 * np.sin(0.3 * k), "x_hat.u": 0.1, "x_hat.w": -0.05, "x_hat.q": 0.01}


SHORT = {"record_length": 2.0, "f_min": 0.4, "f_max": 1.0, "buoy_x": 48.5, "N": 5}  # valid after 2 s


class TestDswpFmu(FmuContract):
    # The relative Munk term: dtau_dnu is not zero, through FMI too.
    case = FmuCase("DSWP", params={**SHORT, "munk": "relative"}, inputs=buoy_and_estimate, n_steps=30, t0=10.0)
    other_params = {"estimator": "fft", "update_interval": 4, "noise_std": 0.01}


class TestDswpFftFmu(FmuContract):
    case = FmuCase("DSWP", params={**SHORT, "estimator": "fft", "update_interval": 3, "noise_std": 0.02,
                                   "noise_seed": 7, "drag": "relative"}, inputs=buoy_and_estimate,
                   n_steps=30)
    other_params = {"estimator": "ls"}
