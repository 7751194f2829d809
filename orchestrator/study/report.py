"""The report of a study (:mod:`orchestrator.study`): tables of the tracking and power
figures per case and controller over the seeds, the paired comparisons (the paper's
NMPC-against-FF reductions), the paper's headline numbers beside ours, and the figures
(:mod:`orchestrator.study.figures`). Regenerate it from a study folder with
``python -m orchestrator.report results/paper``.

Per run (from its ``summary.json``, the master's metrics over the mission window
[warmup, stop] of the TRUE pose against the reference, :mod:`orchestrator.observers`):

==================  =====  ============================================================
metric              unit   definition
==================  =====  ============================================================
``<dof>_rmse``      m/deg  RMSE of eta - x_ref (surge x, heave depth, pitch theta in deg)
``<dof>_max``       m/deg  maximum absolute error
``power``           W      mean thruster electrical power (:mod:`orchestrator.power`)
``ratio_<dof>``     W m    power relative to the normalised RMSE (below); pitch in W rad
``ratio_position``  W m    the same with the position RMSE sqrt(RMSE_x^2 + RMSE_z^2)
==================  =====  ============================================================

Power relative to normalised RMSE (the paper's Fig. `traj_power`(b): "the power consumption
relative to normalised RMSE error, where the normalisation is 1/RMSE"): the normalised RMSE
is the performance 1/RMSE, and the power relative to it is P / (1/RMSE) = P RMSE, the power
spent per unit of tracking performance (lower is better; constant across controllers when a
power increase buys a proportional RMSE reduction, the paper's reading: "the additional power
consumed by the predictive strategies is utilised effectively"). Its unit is W m, not the
paper's W/m: P / RMSE (W/m) would grow as the tracking improves, the opposite of the paper's
reading, so we take the unit as a typesetting slip. The paper's power model is not stated
and its values (0.4-0.5 for W1, about 0.2 for W2 and W3) are two orders of magnitude below
ours (our T200 model gives hundreds of watts); compare the pattern across controllers and
cases, not the magnitude.

Statistics over the seeds: :mod:`orchestrator.study.statistics` (mean +- the 95 % Student t
half-width; reductions paired by seed). Runs whose status is not "ok" are listed and left
out of the statistics. A study run on fewer controllers, cases or seeds than its file says
so in the title ("subset: ..."), and one of fewer than 5 seeds opens with a warning that
its intervals are wide (:func:`orchestrator.study.results.subset_note`, ``warnings``; both
also in report.json and above every figure).

Loss of control (the run's ``metrics.loss_of_control`` in summary.json,
:func:`orchestrator.outcome.loss_of_control` on the true pose and reference over the mission
window: |pitch| > 90 deg or a position error > 2.5 m): such a run stays in the statistics
(leaving it out would flatter its controller) and is flagged beside them; the rate per
controller and case is given with its 95 % Wilson interval (loss_of_control.csv).
"""
from __future__ import annotations

import csv
import json
import math
import sys

from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

from . import statistics as rs
from .results import (DOF_UNIT, DOFS, FINAL_COLUMNS, METRICS, OK, PAPER, REDUCED, Run,  # noqa: F401 - re-exported
                      find as _find, load_runs, run_values, subset_note, warnings)

# ---------------------------------------------------------------------------- analysis
def samples(runs: Sequence[Run], controller: str, case: str, metric: str) -> Dict[int, float]:
    """seed index -> value of ``metric`` over the successful runs of controller and case."""
    return {r.seed_index: r.values[metric] for r in runs
            if r.ok and r.controller == controller and r.case == case and metric in r.values}


def analyse(manifest: Dict[str, Any], runs: Sequence[Run]) -> Dict[str, Any]:
    """Every number of the report: per (controller, case, metric) estimates, paired
    reductions per comparison, case and quantity (and their average over the cases), and the
    paper's claims."""
    cases, controllers = manifest["cases"], list(manifest["controllers"])
    results = []
    for ctrl in controllers:
        for case in cases:
            for metric, (unit, _) in METRICS.items():
                s = samples(runs, ctrl, case, metric)
                est = rs.estimate(list(s.values()))
                results.append({"controller": ctrl, "case": case, "metric": metric, "unit": unit,
                                **est.as_dict(), "seed0": s.get(0)})
    reductions = []
    for comp in manifest["compare"]:
        c, b = comp["candidate"], comp["baseline"]
        per_case: Dict[str, Dict[str, Dict[int, float]]] = {}
        for case in cases:
            per_case[case] = {}
            for q, metric in REDUCED.items():
                per_case[case][q] = rs.reductions(samples(runs, c, case, metric), samples(runs, b, case, metric))
            # power change (%): positive when the candidate uses more
            red = rs.reductions(samples(runs, c, case, "power"), samples(runs, b, case, "power"))
            per_case[case]["power_increase"] = {i: -v for i, v in red.items()}
        for case in cases:
            for q, values in per_case[case].items():
                reductions.append(_reduction_row(comp, case, q, values))
        for q in list(REDUCED) + ["power_increase"]:
            reductions.append(_reduction_row(comp, "average", q, _average([per_case[k][q] for k in cases])))
        for name, qs in (("position", ("surge", "heave")), ("attitude", ("pitch",))):
            for kind in ("rmse", "max"):
                sets = [per_case[k][f"{d}_{kind}"] for k in cases for d in qs]
                reductions.append(_reduction_row(comp, "average", f"{name}_{kind}", _average(sets)))
    claims = paper_claims(cases, reductions, results)
    return {"results": results, "reductions": reductions, "claims": claims,
            "loss_of_control": loss_rates(runs, controllers, cases)}


def loss_rates(runs: Sequence[Run], controllers: Sequence[str], cases: Sequence[str]) -> List[Dict[str, Any]]:
    """Per controller and case: the runs (of those that completed) that lost control, as a
    rate with its 95 % Wilson interval (:func:`orchestrator.study.statistics.wilson`)."""
    out = []
    for ctrl in controllers:
        for case in cases:
            mine = [r for r in runs if r.ok and r.controller == ctrl and r.case == case]
            k = sum(1 for r in mine if r.control.get("lost_control"))
            out.append({"controller": ctrl, "case": case, **rs.wilson(k, len(mine)).as_dict()})
    return out


def _average(sets: Sequence[Dict[int, float]]) -> Dict[int, float]:
    """Per seed, the mean over the sets (only seeds present in every set)."""
    if not sets:
        return {}
    common = set(sets[0]).intersection(*sets[1:])
    return {i: sum(s[i] for s in sets) / len(sets) for i in sorted(common)}


def _reduction_row(comp, case, quantity, values: Dict[int, float]) -> Dict[str, Any]:
    est = rs.estimate(list(values.values()))
    return {"candidate": comp["candidate"], "baseline": comp["baseline"], "label": comp["label"], "case": case,
            "quantity": quantity, **est.as_dict(), "seed0": values.get(0), "samples": values}


def paper_claims(cases: Sequence[str], reductions, results) -> List[Dict[str, Any]]:
    """The paper's headline numbers (NMPC against FF) beside ours; empty when the study has
    no nmpc-vs-ff comparison."""
    if not _find(reductions, candidate="nmpc", baseline="ff"):
        return []
    sel = dict(candidate="nmpc", baseline="ff")
    out = []

    def add(claim, paper, row, kind, seed0=None):
        if row is None or row["n"] in (0, None):
            return
        seed0 = row.get("seed0") if seed0 is None else seed0
        mean, half = row["mean"], row["half"]
        if kind == "at least":
            verdict = "reached" if mean >= paper else "not reached"
        else:
            inside = half is not None and abs(mean - paper) <= half
            verdict = "consistent" if inside else ("larger reduction" if mean > paper else "smaller reduction")
        out.append({"claim": claim, "paper": paper, "mean": mean, "half": half, "n": row["n"],
                    "where": row["case"], "verdict": verdict, "seed0": seed0})

    for d in DOFS:
        rows = [r for r in (_find(reductions, **sel, case=k, quantity=f"{d}_rmse") for k in cases) if r and r["n"]]
        if rows:
            worst = min(rows, key=lambda r: r["mean"])
            firsts = [r["seed0"] for r in rows if r["seed0"] is not None]
            add(f"RMSE reduction in {d}, smallest over the cases (paper: at least)",
                PAPER["rmse_min"][d], worst, "at least", min(firsts) if firsts else None)
    add("RMSE reduction, position (surge, heave), average over the cases", PAPER["rmse_avg_position"],
        _find(reductions, **sel, case="average", quantity="position_rmse"), "about")
    add("RMSE reduction, attitude (pitch), average over the cases", PAPER["rmse_avg_attitude"],
        _find(reductions, **sel, case="average", quantity="attitude_rmse"), "about")
    if "W3" in cases:
        add("RMSE reduction in pitch, W3 (the paper's largest)", PAPER["rmse_pitch_W3"],
            _find(reductions, **sel, case="W3", quantity="pitch_rmse"), "about")
    # The paper's max-error averages leave out heave W3 (its one increase).
    pos = [_find(reductions, **sel, case=k, quantity=f"{d}_max") for k in cases for d in ("surge", "heave")
           if not (k == "W3" and d == "heave")]
    pos = [r for r in pos if r and r["n"]]
    if pos:
        add("max-error reduction, position, average (heave W3 left out, as in the paper)",
            PAPER["max_avg_position"], _mean_row(pos, "average"), "about")
    att = [r for r in (_find(reductions, **sel, case=k, quantity="pitch_max") for k in cases) if r and r["n"]]
    if att:
        add("max-error reduction, attitude, average over the cases", PAPER["max_avg_attitude"],
            _mean_row(att, "average"), "about")
    if "W3" in cases:
        add("max-error reduction in heave, W3 (the paper: a 5 % increase)", PAPER["max_heave_W3"],
            _find(reductions, **sel, case="W3", quantity="heave_max"), "about")
        add("max-error reduction in pitch, W3", PAPER["max_pitch_W3"],
            _find(reductions, **sel, case="W3", quantity="pitch_max"), "about")
    return out


def _mean_row(rows, case) -> Dict[str, Any]:
    """Per-seed mean of several reduction rows, as a row."""
    sets = [r["samples"] for r in rows]
    values = _average(sets)
    est = rs.estimate(list(values.values()))
    return {"case": case, **est.as_dict(), "seed0": values.get(0), "samples": values}


# ---------------------------------------------------------------------------- writing
def _fmt_rate(r: Dict[str, Any]) -> str:
    """k/n with the rate's 95 % Wilson interval in %."""
    if not r["n"]:
        return "0/0"
    return f"{r['k']}/{r['n']} [{100 * r['low']:.0f}, {100 * r['high']:.0f}] %"


def fmt(mean, half=None, digits=3) -> str:
    if mean is None or (isinstance(mean, float) and not math.isfinite(mean)):
        return "-"
    s = f"{mean:.{digits}g}"
    if half is not None and isinstance(half, float) and math.isfinite(half):
        s += f" ± {half:.2g}"
    return s


def fmt_pct(mean, half=None) -> str:
    if mean is None or not math.isfinite(mean):
        return "-"
    s = f"{mean:+.0f}"
    if half is not None and math.isfinite(half):
        s += f" ± {half:.0f}"
    return s + " %"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> List[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def markdown(manifest, runs: Sequence[Run], analysis, figures: Sequence[Path]) -> str:
    cases = manifest["cases"]
    ctrls = manifest["controllers"]
    label = {k: v["label"] for k, v in ctrls.items()}
    ok = [r for r in runs if r.ok]
    exp = _experiment(runs)
    subset = subset_note(manifest)
    L = [f"# Study {manifest['name']}" + (f" (subset: {subset})" if subset else ""), ""]
    for warning in warnings(manifest):
        L += [f"> **Warning:** {warning}", ""]
    if manifest.get("description"):
        L += [manifest["description"], ""]
    M = manifest["seeds"]
    L += [f"- Cases: {', '.join(cases)}; controllers: "
          + ", ".join(f"{label[k]} (`{k}`: {v['scenario']})" for k, v in ctrls.items()),
          f"- Seeds: M = {M} (run i: sea.seed = {manifest['wave_seed']} + i, noise.seed = "
          f"{manifest['noise_seed']} + i; seed 0 is the scenario files' own run)",
          f"- Mission window: {exp}",
          f"- Runs: {len(ok)} of {len(runs)} ok, {_executor(manifest)}, study wall time "
          f"{manifest['wall_s']:.0f} s (client on {manifest.get('cpu_count')} core(s))",
          "- Values: mean ± half-width of the 95 % confidence interval (Student t, n - 1 dof) over "
          "the seeds" + (" (one seed: no interval)" if M < 2 else "") + "; 'lost control': runs that lost "
          "control of those that completed, with the 95 % Wilson interval of the rate", ""]
    lost = (manifest.get("executor") or {}).get("lost")
    if lost:
        L += [f"**The Dask scheduler at {lost.get('scheduler')} was lost at {lost.get('time')} "
              f"({lost.get('reason')}): {len(lost.get('runs_not_run') or [])} run(s) were not run, and the "
              f"tables below hold only the runs that finished before. `--reuse` completes the study.**", ""]
    bad = [r for r in runs if not r.ok]
    if bad:
        L += ["## Runs that did not succeed", ""]
        L += _table(["run", "status", "message"], [[r.key, r.status, r.message.replace("|", "/")[:300]] for r in bad])
        L += [""]

    res = analysis["results"]
    L += ["## Tracking error and power per case and controller", "",
          "RMSE and maximum error of the true pose against the reference over the mission window; "
          "power: mean thruster electrical power; P·RMSE: power relative to the normalised RMSE "
          "1/RMSE (see Definitions).", ""]
    head = ["case", "controller", "n", "lost control", "RMSE surge (m)", "RMSE heave (m)", "RMSE pitch (deg)", "max surge (m)",
            "max heave (m)", "max pitch (deg)", "power (W)", "P·RMSE surge (W m)", "P·RMSE heave (W m)",
            "P·RMSE pitch (W rad)"]
    rows = []
    for case in cases:
        for ctrl in ctrls:
            cells = []
            n = 0
            for metric in ("surge_rmse", "heave_rmse", "pitch_rmse", "surge_max", "heave_max", "pitch_max", "power",
                           "ratio_surge", "ratio_heave", "ratio_pitch"):
                r = _find(res, controller=ctrl, case=case, metric=metric)
                n = max(n, r["n"] or 0)
                cells.append(fmt(r["mean"], r["half"]))
            mine = [r for r in ok if r.controller == ctrl and r.case == case]
            lc = _find(analysis["loss_of_control"], controller=ctrl, case=case)
            rows.append([case, label[ctrl], str(n), _fmt_rate(lc)] + cells)
    L += _table(head, rows) + [""]
    lost_runs = [r for r in ok if r.control.get("lost_control")]
    if lost_runs:
        L += ["Runs that lost control (|pitch| > 90 deg or a position error > 2.5 m in the mission window; "
              "they stay in the statistics):", ""]
        L += _table(["run", "first at (s)", "reason", "outcome (first event at, s)", "max abs pitch (deg)",
                     "max position error (m)"],
                    [[r.key, fmt(r.control.get("time")), r.control.get("reason"),
                      (f"{r.outcome} ({fmt(r.events[0].get('time'))})" if r.events else r.outcome or "-"),
                      fmt(r.control.get("max_abs_pitch_deg")), fmt(r.control.get("max_position_error"))]
                     for r in lost_runs]) + [""]

    reds = analysis["reductions"]
    if manifest["compare"]:
        L += ["## Comparisons (reductions paired by seed)", "",
              "Reduction 100 (1 - candidate / baseline) of the RMSE and of the maximum error, per seed, then "
              "mean ± 95 % interval over the seeds; positive: the candidate tracks better. Power: the "
              "candidate's increase. 'average': per seed, the mean over the cases.", ""]
        head = ["comparison", "case", "RMSE surge", "RMSE heave", "RMSE pitch", "max surge", "max heave", "max pitch",
                "power increase"]
        rows = []
        for comp in manifest["compare"]:
            for case in list(cases) + ["average"]:
                cells = []
                for q in ("surge_rmse", "heave_rmse", "pitch_rmse", "surge_max", "heave_max", "pitch_max",
                          "power_increase"):
                    r = _find(reds, candidate=comp["candidate"], baseline=comp["baseline"], case=case, quantity=q)
                    cells.append(fmt_pct(r["mean"], r["half"]) if r else "-")
                rows.append([comp["label"], case] + cells)
        L += _table(head, rows) + [""]
        avg_rows = []
        for comp in manifest["compare"]:
            cells = []
            for q in ("position_rmse", "attitude_rmse", "position_max", "attitude_max"):
                r = _find(reds, candidate=comp["candidate"], baseline=comp["baseline"], case="average", quantity=q)
                cells.append(fmt_pct(r["mean"], r["half"]) if r else "-")
            avg_rows.append([comp["label"]] + cells)
        L += ["Averages over the cases, position = surge and heave, attitude = pitch (the paper's Conclusions):", ""]
        L += _table(["comparison", "RMSE position", "RMSE attitude", "max position", "max attitude"], avg_rows) + [""]

    if analysis["claims"]:
        L += ["## Against the paper (NMPC against FF)", "",
              "The paper reports one run per case; ours are over M seeds ('seed 0 alone': the scenario "
              "files' own run, the single run closest to the paper's). 'at least' claims are checked "
              "against the smallest mean over the cases.", ""]
        rows = [[c["claim"], f"{c['paper']:+.1f} %", fmt_pct(c["mean"], c["half"]), str(c["n"]), c["where"],
                 c["verdict"], fmt_pct(c["seed0"])] for c in analysis["claims"]]
        L += _table(["claim", "paper", "ours", "seeds", "where", "verdict", "seed 0 alone"], rows) + [""]
        if any(not r.ok for r in runs if r.controller in ("nmpc", "ff")):
            L += ["Seeds whose NMPC or FF run did not succeed are left out of the paired reductions (the "
                  "'seeds' column counts those kept); see 'Runs that did not succeed'.", ""]
        L += ["Power relative to normalised RMSE (P·RMSE, W m) against the paper's values:", ""]
        rows = []
        for case in cases:
            vals = []
            for ctrl in ctrls:
                r = _find(res, controller=ctrl, case=case, metric="ratio_position")
                vals.append(f"{label[ctrl]} {fmt(r['mean'], r['half'])}")
            rows.append([case, PAPER["ratio"].get(case, "-"), "; ".join(vals)])
        L += _table(["case", "paper", "ours: power x position RMSE (W m)"], rows) + [""]
        L += ["Power: the paper reports more power for the predictive controllers in every case. Ours "
              "(mean W): " + "; ".join(
                  f"{case}: " + ", ".join(f"{label[c]} {fmt(_find(res, controller=c, case=case, metric='power')['mean'])}"
                                          for c in ctrls) for case in cases), ""]

    extras = [r for r in ok if r.extra]
    if extras:
        L += ["## Solver fallbacks and overruns (NMPC runs)", ""]
        L += _table(["run", "fallbacks", "overruns"],
                    [[r.key, f"{r.extra.get('fallbacks', math.nan):.0f}", f"{r.extra.get('overruns', math.nan):.0f}"]
                     for r in extras]) + [""]

    if figures:
        L += ["## Figures", ""]
        L += [f"![{p.stem}]({p.name})" for p in figures] + [""]
    L += ["## Definitions", "",
          "- Errors e = eta - x_ref of the true pose (vehicle.eta) against the reference (reference.x_ref), at "
          "every communication point of the mission window [warmup, stop] (`orchestrator/observers.py`).",
          "- Power: thrust per thruster from mu, P = c |T|^1.5 per thruster fitted to the T200 datasheet "
          "(`orchestrator/power.py`); the paper does not state its power model.",
          "- P·RMSE: the paper's \"power consumption relative to normalised RMSE, where the normalisation is "
          "1/RMSE\" read as P / (1/RMSE) = P RMSE (W m; the paper prints W/m); `orchestrator/study/report.py`.",
          "- Intervals: mean ± t(0.975, n - 1) s / sqrt(n) over the seeds; reductions paired by seed "
          "(`orchestrator/study/statistics.py`).", ""]
    return "\n".join(L)


def _executor(manifest) -> str:
    """Where the runs ran (study.json's executor; older manifests: the worker count)."""
    ex = manifest.get("executor") or {}
    if not ex.get("kind"):
        return f"{manifest.get('workers')} worker(s)"
    n = len(ex.get("workers") or [])
    return f"{'a local' if ex['kind'] == 'local' else 'an external'} Dask cluster of {n} worker(s)"


def _experiment(runs: Sequence[Run]) -> str:
    for r in runs:
        try:
            s = json.loads((r.folder / "summary.json").read_text())
        except (OSError, ValueError):
            continue
        e = s.get("experiment", {})
        return (f"[{e.get('warmup'):g}, {e.get('stop'):g}] s of a run from {e.get('start'):g} s, step "
                f"{e.get('step'):g} s")
    return "(no run summary)"


def _write_csv(path: Path, header: Sequence[str], rows) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        for row in rows:
            w.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v) for v in row])
    return path


def write_report(out_dir, figures: bool = True) -> List[Path]:
    """Write the report of the study in ``out_dir`` (report.md, results.csv, runs.csv,
    reductions.csv, loss_of_control.csv, report.json and the figures); return the files
    written."""
    out_dir = Path(out_dir)
    manifest, runs = load_runs(out_dir)
    analysis = analyse(manifest, runs)
    files = []
    figs: List[Path] = []
    if figures:
        from . import figures as report_figures

        figs = report_figures.write_all(out_dir, manifest, runs, analysis)
    metrics = list(METRICS)
    files.append(_write_csv(out_dir / "runs.csv",
                            ["key", "controller", "case", "seed_index", "sea_seed", "noise_seed", "status", "message"]
                            + metrics + list(FINAL_COLUMNS) + ["lost_control", "max_abs_pitch_deg", "outcome",
                                                               "first_event_s", "wall_s", "folder"],
                            [[r.key, r.controller, r.case, r.seed_index, r.sea_seed, r.noise_seed, r.status,
                              r.message] + [r.values.get(m) for m in metrics]
                             + [r.extra.get(k) for k in FINAL_COLUMNS]
                             + [r.control.get("lost_control"), r.control.get("max_abs_pitch_deg"), r.outcome,
                                (r.events[0].get("time") if r.events else None)]
                             + [r.wall_s, str(r.folder.relative_to(out_dir))] for r in runs]))
    cols = ["n", "mean", "half", "std", "low", "high", "seed0"]
    files.append(_write_csv(out_dir / "results.csv", ["controller", "case", "metric", "unit"] +
                            ["n", "mean", "ci95_half", "std", "min", "max", "seed0"],
                            [[r["controller"], r["case"], r["metric"], r["unit"]] + [r[c] for c in cols]
                             for r in analysis["results"]]))
    files.append(_write_csv(out_dir / "reductions.csv",
                            ["candidate", "baseline", "label", "case", "quantity", "n", "mean_pct", "ci95_half_pct",
                             "std", "min", "max", "seed0"],
                            [[r["candidate"], r["baseline"], r["label"], r["case"], r["quantity"]]
                             + [r[c] for c in cols] for r in analysis["reductions"]]))
    files.append(_write_csv(out_dir / "loss_of_control.csv",
                            ["controller", "case", "lost", "n", "rate", "wilson95_low", "wilson95_high"],
                            [[r["controller"], r["case"], r["k"], r["n"], r["rate"], r["low"], r["high"]]
                             for r in analysis["loss_of_control"]]))
    doc = {"study": {k: v for k, v in manifest.items() if k != "runs"},
           "runs": [{"key": r.key, "controller": r.controller, "case": r.case, "seed_index": r.seed_index,
                     "sea_seed": r.sea_seed, "noise_seed": r.noise_seed, "status": r.status, "message": r.message,
                     "values": r.values, "extra": r.extra, "control": r.control, "outcome": r.outcome,
                     "events": r.events, "wall_s": r.wall_s}
                    for r in runs],
           "metrics": {k: {"unit": u, "description": d} for k, (u, d) in METRICS.items()},
           "results": analysis["results"],
           "reductions": [{k: v for k, v in r.items() if k != "samples"}
                          | {"samples": {str(i): x for i, x in r["samples"].items()}} for r in analysis["reductions"]],
           "claims": analysis["claims"], "loss_of_control": analysis["loss_of_control"], "paper": PAPER, "figures": [p.name for p in figs],
           "subset": subset_note(manifest), "warnings": warnings(manifest)}
    (out_dir / "report.json").write_text(json.dumps(_finite(doc), indent=2, allow_nan=False, default=str) + "\n")
    files.append(out_dir / "report.json")
    (out_dir / "report.md").write_text(markdown(manifest, runs, analysis, figs))
    files.append(out_dir / "report.md")
    return files + figs


def _finite(value):
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def main(argv: Optional[List[str]] = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m orchestrator.report",
                                description="Write the report of a study folder (study.json and runs/).")
    p.add_argument("folder", type=Path)
    p.add_argument("--no-figures", action="store_true")
    a = p.parse_args(argv)
    if not (a.folder / "study.json").is_file():
        print(f"error: {a.folder} has no study.json", file=sys.stderr)
        return 2
    from ..locks import FolderLock

    try:
        with FolderLock(a.folder, "study folder"):   # not while a study writes it
            files = write_report(a.folder, figures=not a.no_figures)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for f in files:
        print(f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
