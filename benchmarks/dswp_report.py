"""Accuracy and cost of the DSWP predictor (components.dswp), in-process on the models.

For the paper's sea states W1-W3 (measured buoy spectra, resampled on 300 frequencies so
that the true sea is not periodic over any record; second-order terms on, as in the
WaveField) and a vehicle held 50 m down-wave of the buoy at 8 m depth, the predictor runs on
the true buoy record, and every second its prediction over the next 10 s is compared with
the truth (``WaveField``: the elevation above the vehicle and the wave load tau_E at its
pose). Reported: the RMS error normalised by the standard deviation of the true quantity,
against look-ahead time; the predictable window (eq. `dswp_time_period`); the same for the
paper's plain FFT, a Hann-tapered FFT, other record lengths, thresholds, ridge and buoy
noise; the median time per step for N = 20 (wall and CPU); with ``--closed-loop`` the C-PD
and FF scenarios (scenarios/cpd_W*.toml, ff_W*.toml) through the co-simulation master.

    python benchmarks/dswp_report.py [--closed-loop] [--quick]

Figures (docs/figures/dswp/): spectrum_W*.png (estimated spectrum with its thresholds),
space_time_W*.png (space-time diagram of the predictable region), error_vs_lead.png.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from components.dswp import DSWP
from components.dswp.estimators import fft_bins
from components.waves import WaveComponents, WaveField, wave_loads

DT = 0.1
X_V, DEPTH_V = 50.0, 8.0
LEADS = (0.0, 1.0, 2.0, 5.0, 10.0)
FIG_DIR = Path(__file__).resolve().parent.parent / "docs" / "figures" / "dswp"


def truth(case: str, seed: int = 1) -> WaveField:
    return WaveField(sea_state=case, wave_seed=seed, n_components=300)


def evaluate(field: WaveField, t_end: float = 700.0, every: int = 10, n_lead: int = 100,
             hann: bool = False, **kw):
    """Normalised RMS error of zeta and tau_E against look-ahead, and the mean window."""
    p = DSWP(N=n_lead, **kw)
    x_hat = np.array([X_V, DEPTH_V, 0.0, 0.0, 0.0, 0.0])
    tk = np.arange(int(round(t_end / DT))) * DT
    zb = field.waves.elevation(0.0, tk)
    lead = np.arange(n_lead + 1) * DT
    ez, et, zt, tt, win = [], [], [], [], []
    for k, t in enumerate(tk):
        inp = {"zeta_buoy": zb[k:k + 1], "x_hat": x_hat}
        if p._full() and k % every == 0:
            if hann:
                z_pred, tau_pred = _hann_prediction(p, field, t, zb[k], lead)
            else:
                out = p.output(t, inp)
                z_pred = out["zeta_pred"]
                tau_pred = out["tau_pred"].reshape(-1, 3)
                win.append((out["window_start"][0], out["window_end"][0]))
            z_true = field.waves.elevation(X_V, t + lead)
            tau_true = wave_loads(field.waves, X_V, DEPTH_V, 0.0, t + lead)
            ez.append(z_pred - z_true)
            et.append(tau_pred - tau_true)
            zt.append(z_true)
            tt.append(tau_true)
        p.advance(t, DT, inp)
    ez, et = np.array(ez), np.array(et)
    z_std = np.std(zt)
    t_std = np.array(tt).reshape(-1, 3).std(axis=0)
    rz = np.sqrt(np.mean(ez ** 2, axis=0)) / z_std
    rt = np.sqrt(np.mean(et ** 2, axis=0)) / t_std
    return lead, rz, rt, (np.mean(win, axis=0) if win else (np.nan, np.nan)), p


def _hann_prediction(p: DSWP, field: WaveField, t: float, zeta_now: float, lead):
    """A Hann-tapered FFT (amplitudes corrected by the window's mean), otherwise as "fft"."""
    y = p.record(zeta_now)
    J = y.size
    w = np.hanning(J)
    n = fft_bins(J, DT, p.f_min, p.f_max)
    F = np.fft.rfft(y * w)[n]
    omega = 2 * np.pi * n / (J * DT)
    a = 2 * np.abs(F) / w.sum()
    t_start = t - (J - 1) * DT
    keep = a >= p.amplitude_threshold * a.max()
    sea = WaveComponents.from_omega(a[keep], omega[keep], (omega * t_start - np.angle(F))[keep],
                                    p.water_depth, second_order=False)
    return sea.elevation(X_V, t + lead), wave_loads(sea, X_V, DEPTH_V, 0.0, t + lead)


def row(label, lead, rz, rt, win):
    idx = [int(round(L / DT)) for L in LEADS]
    z = " ".join(f"{rz[i]:5.3f}" for i in idx)
    x = " ".join(f"{rt[i, 0]:5.3f}" for i in idx[:3])
    zz = " ".join(f"{rt[i, 1]:5.3f}" for i in idx[:3])
    m = " ".join(f"{rt[i, 2]:5.3f}" for i in idx[:3])
    return f"| {label:<28} | {z} | {x} | {zz} | {m} | {win[0]:6.1f} {win[1]:5.2f} |"


HEADER = ("| case / predictor             | zeta at 0 1 2 5 10 s          | X_E at 0 1 2 s    "
          "| Z_E at 0 1 2 s    | M_E at 0 1 2 s    | window s  |")


def timing(field: WaveField, n_steps: int = 1000, **kw) -> tuple:
    """(median wall, median thread CPU) time [ms] of output() + advance() per step over
    ``n_steps`` steps, N = 20, record full. The median per step is robust to the other
    work of a shared machine; the CPU time is not inflated by waiting for a core."""
    p = DSWP(N=20, **kw)
    x_hat = np.array([X_V, DEPTH_V, 0.0, 0.0, 0.0, 0.0])
    n = p.n_samples + n_steps
    zb = field.waves.elevation(0.0, np.arange(n) * DT)
    for k in range(p.n_samples):
        p.advance(k * DT, DT, {"zeta_buoy": zb[k:k + 1], "x_hat": x_hat})
    wall, cpu = [], []
    for k in range(p.n_samples, n):
        inp = {"zeta_buoy": zb[k:k + 1], "x_hat": x_hat}
        t0, c0 = time.perf_counter(), time.thread_time()
        p.output(k * DT, inp)
        p.advance(k * DT, DT, inp)
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(wall)), 1e3 * float(np.median(cpu))


def figures(fields, results):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    FIG_DIR.mkdir(parents=True, exist_ok=True)
    paths = []
    for case, field in fields.items():
        p = results[(case, "ls")][4]
        est = p._stored
        f = est.frequency
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        ax.plot(f, est.amplitude, color="0.6", lw=0.8, label="estimated (least squares)")
        ax.plot(f[est.retained], est.amplitude[est.retained], ".", ms=3, label="retained")
        ax.axvline(p.f_min, color="k", ls="--", lw=0.8, label="frequency thresholds")
        ax.axvline(p.f_max, color="k", ls="--", lw=0.8)
        ax.axhline(p.amplitude_threshold * est.amplitude.max(), color="r", ls=":", lw=0.8,
                   label="amplitude threshold")
        fb, Sb = field.spectrum
        ax2 = ax.twinx()
        ax2.plot(fb, Sb, color="C2", lw=1.0, label="buoy spectrum S(f)")
        ax2.set_ylabel("S(f) [m$^2$/Hz]", color="C2")
        ax.set_xlabel("f [Hz]")
        ax.set_ylabel("component amplitude [m]")
        ax.set_title(f"{case}: spectrum of the {p.record_length:g} s buoy record")
        ax.set_xlim(0, 0.6)
        ax.legend(loc="upper right", fontsize=7)
        fig.tight_layout()
        paths.append(FIG_DIR / f"spectrum_{case}.png")
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)

        # space-time diagram: x from the buoy to beyond the vehicle, t relative to now
        speeds = p._speed[est.retained]
        c_min, c_max = speeds.min(), speeds.max()
        T_M = p.record_length
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        x = np.linspace(0, 70, 50)
        ax.fill_between(x, x / c_min - T_M, x / c_max, where=x / c_min - T_M <= x / c_max,
                        color="C0", alpha=0.25, label="predictable region")
        ax.plot(x, x / c_max, "C0", lw=1, label=f"fastest retained, c = {c_max:.1f} m/s")
        ax.plot(x, x / c_min - T_M, "C1", lw=1, label=f"slowest retained, c = {c_min:.2f} m/s")
        ax.plot([0, 0], [-T_M, 0], "k", lw=3, label="buoy record")
        s, e = p.window(est, X_V)
        ax.plot([X_V, X_V], [max(s, -T_M), e], "r", lw=3,
                label=f"window at x_P = {X_V:g} m: [{s:.1f}, {e:.2f}] s")
        ax.axhline(0.0, color="0.5", lw=0.5)
        ax.set_xlabel("x [m] (buoy at 0)")
        ax.set_ylabel("t - t_now [s]")
        ax.set_ylim(-T_M - 5, 12)
        ax.set_title(f"{case}: space-time diagram (group velocity)")
        ax.legend(loc="lower right", fontsize=7)
        fig.tight_layout()
        paths.append(FIG_DIR / f"space_time_{case}.png")
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for case in fields:
        for est, ls in (("ls", "-"), ("fft", "--")):
            lead, rz, rt, win, _ = results[(case, est)]
            axes[0].plot(lead, rz, ls, label=f"{case} {est}")
            axes[1].plot(lead, rt[:, 0], ls, label=f"{case} {est} X_E")
    axes[0].set_title("elevation above the vehicle")
    axes[1].set_title("surge load X_E")
    for ax in axes:
        ax.set_xlabel("look-ahead [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("RMS error / std of truth")
    axes[0].set_ylim(0, 1.2)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    paths.append(FIG_DIR / "error_vs_lead.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


def closed_loop():
    from orchestrator.run import run

    root = Path(__file__).resolve().parent.parent
    print("\n| case | controller | RMSE surge m | heave m | pitch deg | mean power W |")
    print("|---|---|---|---|---|---|")
    for case in ("W1", "W2", "W3"):
        for ctrl in ("cpd", "ff"):
            o = run(root / "scenarios" / f"{ctrl}_{case}.toml", out_dir=f"results/{ctrl}_{case}",
                    quiet=True, figures=False)
            m = o.summary["metrics"]
            print(f"| {case} | {ctrl.upper()} | {m['surge']['rmse']:.3f} | {m['heave']['rmse']:.3f} "
                  f"| {m['pitch']['rmse_deg']:.2f} | {float(m['power']['mean_W']):.0f} |", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--closed-loop", action="store_true", help="also run the C-PD and FF scenarios")
    ap.add_argument("--quick", action="store_true", help="W1 only, no variants")
    args = ap.parse_args()
    cases = ("W1",) if args.quick else ("W1", "W2", "W3")
    fields = {c: truth(c) for c in cases}
    results = {}
    print("Normalised RMS prediction error (RMS error / std of the truth) at x_P = 50 m, "
          "depth 8 m; window = mean [start, end] relative to now")
    print(HEADER)
    print("|" + "---|" * 6)
    for case, field in fields.items():
        for est in ("ls", "fft"):
            results[(case, est)] = evaluate(field, estimator=est)
            print(row(f"{case} {est}", *results[(case, est)][:4]), flush=True)
    if not args.quick:
        W1 = fields["W1"]
        variants = [
            ("W1 fft, Hann taper", dict(estimator="fft", hann=True)),
            ("W1 ls, T_M = 120 s", dict(record_length=120.0)),
            ("W1 ls, T_M = 300 s", dict(record_length=300.0, t_end=1000.0)),
            ("W1 fft, T_M = 300 s", dict(record_length=300.0, estimator="fft", t_end=1000.0)),
            ("W1 ls, amplitude thr. 0", dict(amplitude_threshold=0.0)),
            ("W1 ls, amplitude thr. 0.1", dict(amplitude_threshold=0.1)),
            ("W1 ls, ridge 1e-7", dict(ridge=1e-7)),
            ("W1 ls, noise 5 cm", dict(noise_std=0.05, noise_seed=3)),
            ("W1 ls, ridge 1e-7, noise 5 cm", dict(ridge=1e-7, noise_std=0.05, noise_seed=3)),
            ("W1 fft, noise 5 cm", dict(estimator="fft", noise_std=0.05, noise_seed=3)),
            ("W1 ls, second_order on", dict(second_order=True)),
            ("W1 ls, deep, phase (paper)", dict(dispersion="deep", window_velocity="phase")),
            ("W1 fft, deep, phase (paper)", dict(estimator="fft", dispersion="deep",
                                                  window_velocity="phase")),
        ]
        for label, kw in variants:
            print(row(label, *evaluate(W1, **kw)[:4]), flush=True)
    print("\nTime per step, output() + advance(), N = 20 (median of 1000 steps; wall, thread CPU):")
    for label, kw in (("ls, T_M = 60 s (default)", {}), ("fft, T_M = 60 s", {"estimator": "fft"}),
                      ("ls, T_M = 120 s", {"record_length": 120.0}),
                      ("fft, T_M = 300 s", {"estimator": "fft", "record_length": 300.0})):
        wall, cpu = timing(fields["W1"], **kw)
        print(f"  {label:<28} {wall:.3f} ms wall, {cpu:.3f} ms CPU")
    print("\nFigures:")
    for path in figures(fields, results):
        print(f"  {path}")
    if args.closed_loop:
        closed_loop()


if __name__ == "__main__":
    main()
