"""The pitch moment budget of a recorded run: which moment tumbles the vehicle (issue 11).

    python benchmarks/moment_budget.py SCENARIO RESULTS_DIR [--label L] [--event 456 459]
                                       [--figure docs/figures/moment_budget.png] [--finer] [RESULTS_DIR2 ...]

For each row of the run's ``timeseries.csv`` (the true pose and velocity, the control and
the wave load at t_k) the terms of the pitch row of eq. `dynamic_equation`,

    (I_y + M_qdot) q_dot = tau_M + M_E - [C(nu) nu]_M - [D(nu) nu]_M - g_M(eta) - M_udot u_dot,

are evaluated with the vehicle model's own functions (``components.vehicle.dynamics``;
the coefficients from ``components.parameters``, the one copy):

* Munk (absolute): -[C(nu) nu]_M with q = 0, i.e. (Z_wdot - X_udot) u w, the added-mass
  Coriolis moment on the vehicle's own velocity as the model (and the paper) has it;
* Munk (relative): the same on nu - nu_p, the velocity relative to the water, with the
  particle velocity at the hull's centre from the sea of the scenario
  (``components.waves.kinematics`` via ``WaveField``, rebuilt from the scenario's seed);
  not in the model: what the moment would be if it acted on the relative velocity;
* coupling: -M_udot u_dot, the surge-pitch added-mass term moved to the right-hand side,
  u_dot from ``dynamics.rhs`` at the recorded state and inputs;
* M_E: the strip-integrated wave moment (recorded);
* restoring: -g_M(eta) = -z_B B sin(theta); damping: -[D(nu) nu]_M;
* control: tau_max,M mu_M, and the fraction of steps with |mu_M| = 1 (saturated).

It prints RMS and peaks over the mission [warmup, stop] and over an event window, and
writes a figure of the terms around the event. With two results directories (e.g. the
previous and the designed C-PD gains) both go in the table and the figure.

The terms are those of the paper's physics preset (the Munk moment in the vehicle's
Coriolis matrix, on the absolute velocity). A run with other physics options
(``[physics]``, applied in the wave load) records their corrections inside M_E.

``--finer``: also what each finer term of the "full" preset (``components.waves.physics``:
the strip's own velocity -q x' in the relative drag, the frame-rotation term of the fluid
acceleration, the Froude-Krylov moment about the centre of buoyancy) adds to the consistent
preset's load at the run's recorded true pose, velocity and time, in surge, heave and pitch
(RMS and largest magnitude over the mission): the load model with the term on minus off.
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from components import frames                                      # noqa: E402
from components.parameters import TABLE_II                         # noqa: E402
from components.vehicle import dynamics, thrusters                 # noqa: E402
from components.waves import loads, physics                         # noqa: E402
from components.waves.field import WaveField                       # noqa: E402
from orchestrator import scenario as scenario_mod                  # noqa: E402

TERMS = ("munk_abs", "munk_rel", "coupling", "M_E", "restoring", "damping", "control")
LABELS = {"munk_abs": "Munk, absolute nu (model)", "munk_rel": "Munk, nu - nu_p (not in model)",
          "coupling": "coupling -M_udot u_dot", "M_E": "wave moment M_E",
          "restoring": "restoring -z_B B sin(theta)", "damping": "damping -D(q) q",
          "control": "control tau_M"}


def read_series(results: Path) -> dict:
    """The columns of ``results/timeseries.csv`` as float arrays."""
    path = results / "timeseries.csv"
    if not path.is_file():
        raise SystemExit(f"{path}: no such file (run the scenario first)")
    with path.open() as fh:
        rows = list(csv.reader(fh))
    head, data = rows[0], np.array(rows[1:], dtype=float)
    return {name: data[:, i] for i, name in enumerate(head)}


def column(series: dict, name: str) -> np.ndarray:
    if name not in series:
        raise SystemExit(f"timeseries.csv has no column {name!r}; record vehicle.eta, vehicle.nu, "
                         f"controller.mu and waves.tau_E (columns: {sorted(series)})")
    return series[name]


def sea_of(scen) -> WaveField:
    """The scenario's sea, rebuilt in-process with the parameters the run gave its WaveField
    (its own and the bound scenario values: seed, spacing, physics options)."""
    from orchestrator.inprocess import declared_parameters, slave_class
    name = next((n for n, f in scen.fmus.items() if f.fmu == "WaveField"), None)
    if name is None:
        raise SystemExit(f"{scen.source}: no WaveField instance")
    cls = slave_class("WaveField")
    return cls.make_model(scenario_mod.resolve_parameters(scen, name, declared_parameters(cls), "WaveField"))


def budget(series: dict, sea: WaveField, params=TABLE_II) -> dict:
    """The pitch moments (N m) at every recorded t_k (module docstring)."""
    t = column(series, "time")
    eta = np.stack([column(series, f"vehicle.eta.{k}") for k in ("x", "depth", "theta")], 1)
    nu = np.stack([column(series, f"vehicle.nu.{k}") for k in ("u", "w", "q")], 1)
    mu = np.stack([column(series, f"controller.mu.{k}") for k in ("surge", "heave", "pitch")], 1)
    tau_E = np.stack([column(series, f"waves.tau_E.{k}") for k in ("X", "Z", "M")], 1)
    # Particle velocity at the hull's centre, wave frame -> body frame.
    u_p, w_p = sea.waves.velocity(eta[:, 0], frames.depth_to_z(eta[:, 1]), t)
    nu_px, nu_pz = frames.wave_velocity_to_body(u_p, w_p, eta[:, 2])
    out = {k: np.empty(t.size) for k in TERMS}
    for i in range(t.size):
        n = nu[i]
        tau = np.asarray(thrusters.mu_to_tau(mu[i], params), dtype=float)
        munk = np.array([n[0], n[1], 0.0])
        rel = np.array([n[0] - nu_px[i], n[1] - nu_pz[i], 0.0])
        out["munk_abs"][i] = -(dynamics.coriolis(munk, params) @ munk)[2]
        out["munk_rel"][i] = -(dynamics.coriolis(rel, params) @ rel)[2]
        x_dot = dynamics.rhs(np.r_[eta[i], n], tau, tau_E[i], params)
        out["coupling"][i] = -params.M_udot * x_dot[3]
        out["M_E"][i] = tau_E[i, 2]
        out["restoring"][i] = -dynamics.restoring(eta[i], params)[2]
        out["damping"][i] = -(dynamics.damping(n, params) @ n)[2]
        out["control"][i] = tau[2]
    out["t"] = t
    out["theta"] = eta[:, 2]
    out["saturated"] = np.abs(mu[:, 2]) >= 1.0 - 1e-12
    return out


FINER = {"strip_velocity": "rigid", "fluid_acceleration": "body", "froude_krylov_moment": "buoyancy"}


def finer_terms(series: dict, sea: WaveField, params=TABLE_II) -> dict:
    """term -> (n, 3) load [N, N, N m] the term adds to the consistent preset's at every
    recorded t_k (module docstring, ``--finer``)."""
    t = column(series, "time")
    eta = np.stack([column(series, f"vehicle.eta.{k}") for k in ("x", "depth", "theta")], 1)
    nu = np.stack([column(series, f"vehicle.nu.{k}") for k in ("u", "w", "q")], 1)
    inside = eta[:, 1] >= 0.0       # the load model ends at the surface (a breach)
    base = physics.PRESETS["consistent"]

    def load(ph):
        out = np.zeros((t.size, 3))
        out[inside] = loads.wave_loads(sea.waves, eta[inside, 0], eta[inside, 1], eta[inside, 2], t[inside],
                                       params=params, n_strips=sea.n_strips, nu=nu[inside], physics=ph)
        return out
    reference = load(base)
    return {term: load(physics.resolve("consistent", **{term: form})) - reference for term, form in FINER.items()}


def print_finer(label: str, terms: dict, t: np.ndarray, window) -> None:
    sel = (t >= window[0]) & (t <= window[1])
    print(f"\n{label}: what each finer term adds to the consistent load, RMS / largest magnitude")
    print(f"  {'term':<22} {'X [N]':>16} {'Z [N]':>16} {'M [N m]':>16}")
    for term, value in terms.items():
        cells = [f"{np.sqrt(np.mean(v[sel] ** 2)):7.3f} / {np.abs(v[sel]).max():6.3f}" for v in value.T]
        print(f"  {term:<22} " + " ".join(f"{c:>16}" for c in cells))


def summarise(b: dict, window) -> dict:
    sel = (b["t"] >= window[0]) & (b["t"] <= window[1])
    row = {k: (float(np.sqrt(np.mean(b[k][sel] ** 2))), float(b[k][sel].min()), float(b[k][sel].max()))
           for k in TERMS}
    row["theta"] = (float(np.degrees(np.sqrt(np.mean(b["theta"][sel] ** 2)))),
                    float(np.degrees(b["theta"][sel].min())), float(np.degrees(b["theta"][sel].max())))
    row["saturated"] = float(np.mean(b["saturated"][sel]))
    return row


def print_table(label: str, name: str, row: dict) -> None:
    print(f"\n{label}, {name}: pitch moments [N m] RMS, min, max")
    for k in TERMS:
        rms, lo, hi = row[k]
        print(f"  {LABELS[k]:<34} {rms:8.3f} {lo:9.3f} {hi:9.3f}")
    rms, lo, hi = row["theta"]
    print(f"  {'theta [deg]':<34} {rms:8.2f} {lo:9.2f} {hi:9.2f}")
    print(f"  pitch control saturated {100 * row['saturated']:.1f} % of the steps")


def figure(runs, event, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pad = 15.0
    fig, axes = plt.subplots(len(runs), 1, figsize=(9, 3.4 * len(runs)), sharex=True, squeeze=False)
    for ax, (label, b) in zip(axes[:, 0], runs):
        sel = (b["t"] >= event[0] - pad) & (b["t"] <= event[1] + pad)
        for k in ("munk_abs", "munk_rel", "coupling", "M_E", "restoring", "control"):
            ax.plot(b["t"][sel], b[k][sel], label=LABELS[k], lw=1.1)
        ax.axvspan(*event, color="0.85", zorder=0)
        ax.set_ylabel("pitch moment [N m]")
        ax2 = ax.twinx()
        ax2.plot(b["t"][sel], np.degrees(b["theta"][sel]), "k--", lw=0.9, label="theta")
        ax2.set_ylabel("theta [deg]")
        ax.set_title(label)
    axes[0, 0].legend(fontsize=7, ncol=2, loc="upper left")
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    print(f"\nfigure: {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenario", type=Path)
    ap.add_argument("results", type=Path, nargs="+", help="results directories of runs of the scenario")
    ap.add_argument("--label", action="append", help="one label per results directory")
    ap.add_argument("--event", type=float, nargs=2, default=(456.0, 459.0))
    ap.add_argument("--figure", type=Path, default=None)
    ap.add_argument("--finer", action="store_true", help="also the full preset's finer load terms")
    args = ap.parse_args(argv)
    scen = scenario_mod.load(args.scenario)
    labels = args.label or [str(r) for r in args.results]
    if len(labels) != len(args.results):
        raise SystemExit(f"--label given {len(labels)} times for {len(args.results)} results directories")
    sea = sea_of(scen)
    mission = (scen.experiment.warmup, scen.experiment.stop)
    runs = []
    for label, results in zip(labels, args.results):
        series = read_series(results)
        b = budget(series, sea)
        runs.append((label, b))
        print_table(label, f"mission {mission[0]:g}-{mission[1]:g} s", summarise(b, mission))
        print_table(label, f"event {args.event[0]:g}-{args.event[1]:g} s", summarise(b, args.event))
        if args.finer:
            print_finer(f"{label}, mission {mission[0]:g}-{mission[1]:g} s", finer_terms(series, sea), b["t"],
                        mission)
    if args.figure is not None:
        figure(runs, tuple(args.event), args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
