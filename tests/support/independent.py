"""A run's tracking and power figures recomputed from its timeseries.csv alone, as a second
route to the master's metrics (orchestrator/observers.py): RMSE and maximum error of the CSV
columns over the mission window (pitch in degrees), and the thrusters' mean electrical power
from the T200 datasheet and the thruster layout written out here."""
import math
from pathlib import Path

import numpy as np

from components.parameters import TABLE_II

# T200 datasheet at 16 V: 5.25 kgf of thrust at 390 W; electrical power ~ |T|^1.5.
T200_C = 390.0 / (5.25 * 9.80665) ** 1.5


def columns(path: Path) -> dict:
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {h: data[:, i] for i, h in enumerate(header)}


def metrics(run_dir: Path, warmup: float, stop: float) -> dict:
    """surge/heave/pitch _rmse and _max, power and ratio_position of the run in ``run_dir``."""
    col = columns(Path(run_dir) / "timeseries.csv")
    t = col["time"]
    window = (t > warmup - 1e-6) & (t < stop + 1e-6)
    out = {}
    for dof, eta, ref, scale in (("surge", "x", "x", 1.0), ("heave", "depth", "depth", 1.0),
                                 ("pitch", "theta", "theta", 180.0 / math.pi)):
        e = (col[f"vehicle.eta.{eta}"] - col[f"reference.x_ref.{ref}"])[window] * scale
        out[f"{dof}_rmse"] = math.sqrt(float(np.mean(e ** 2)))
        out[f"{dof}_max"] = float(np.max(np.abs(e)))
    # Held control: the samples in [warmup, stop). Each horizontal thruster gives mu_x T_max,
    # the vertical pairs T_max (mu_z +- mu_theta) (minimum-norm split of each channel).
    held = (t > warmup - 1e-6) & (t < stop - 1e-6)
    mu = np.clip(np.column_stack([col[f"controller.mu.{d}"] for d in ("surge", "heave", "pitch")])[held], -1, 1)
    T = TABLE_II.T_max
    p = T200_C * (4 * np.abs(mu[:, 0] * T) ** 1.5 + 2 * np.abs(T * (mu[:, 1] + mu[:, 2])) ** 1.5
                  + 2 * np.abs(T * (mu[:, 1] - mu[:, 2])) ** 1.5)
    out["power"] = float(p.mean())
    out["ratio_position"] = out["power"] * math.hypot(out["surge_rmse"], out["heave_rmse"])
    return out
