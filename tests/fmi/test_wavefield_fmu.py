"""WaveField FMU group: the FMU contract with the vehicle moving through the sea."""
import numpy as np

from .contract import FmuContract
from .harness import FmuCase


def moving_vehicle(k, t):
    return {"eta.x": 50.0 + 0.05 * k, "eta.depth": 8.0 - 0.02 * k, "eta.theta": 0.05 * np.sin(0.2 * k),
            "nu.u": 0.1, "nu.w": -0.05, "nu.q": 0.01 * np.cos(0.2 * k)}


class TestWaveFieldFmu(FmuContract):
    case = FmuCase("WaveField", params={"sea_state": "W2", "wave_seed": 3}, inputs=moving_vehicle,
                   n_steps=30, t0=100.0)
    other_params = {"sea_state": "W3", "wave_seed": 4}


class TestWaveFieldRelativeFmu(FmuContract):
    case = FmuCase("WaveField", params={"drag": "relative", "n_components": 64, "rov.Z_ww": 150.0},
                   inputs=moving_vehicle, n_steps=10)
    other_params = {"drag": "absolute"}
