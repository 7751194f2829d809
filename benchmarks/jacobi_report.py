"""What a Jacobi master costs, and what the controllers' lag compensation gives back.

For C-PD, FF and NMPC in W1-W3 (the scenario files ``scenarios/{cpd,ff,nmpc}_W*.toml`` as
they are: wave seed 1, noise seed 2, or those of run i of a study with ``--seed-index i``; 600 s
with the 300 s mission), three runs each through the co-simulation master:

* ``gauss-seidel``: the paper's loop (the scenario as it is);
* ``jacobi``: ``experiment.algorithm = "jacobi"``, which stands in for a Jacobi-only master
  such as DNV's libcosim (their results agree to 7e-13);
* ``jacobi + lag``: Jacobi with the controller's ``lag_steps = 2`` (``components.control.lag``).

Reported: the mission RMSE of surge, heave (m) and pitch (deg) and the loss-of-control
verdict (``orchestrator.outcome``), as a Markdown table, with the change against
Gauss-Seidel; and, from the FMUs' own ModelStructure, which outputs of each FMU are direct
feedthrough and the Gauss-Seidel order the master derives for each loop::

    python benchmarks/jacobi_report.py [--controllers cpd ff nmpc] [--cases W1 W2 W3]
                                       [--workers 2] [--lag 2] [--seed-index 0]
                                       [--out results/jacobi_report]

Results: ``<out>/report.md``, ``<out>/report.json``, every run's folder ``<out>/runs/*``.
An NMPC run takes 30-110 s (the uncompensated one under Jacobi up to 300 s: it solves twice
per step), a C-PD or FF run 3-15 s; the whole report 6.5-12 min on 2 cores.
"""
from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Dict, List

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
VARIANTS = ("gauss-seidel", "jacobi", "jacobi+lag")
LABELS = {"gauss-seidel": "Gauss-Seidel", "jacobi": "Jacobi", "jacobi+lag": "Jacobi, lag_steps = {lag}"}
CONTROLLERS = {"cpd": "C-PD", "ff": "FF", "nmpc": "NMPC"}


def scenario_data(controller: str, case: str, variant: str, lag: int, seed_index: int = 0) -> Dict[str, Any]:
    from orchestrator import scenario as sc

    data = copy.deepcopy(sc.read_toml(SCENARIOS / f"{controller}_{case}.toml"))
    if seed_index:   # as a study numbers its runs: sea.seed = 1 + i, noise.seed = 2 + i
        data["sea"]["seed"] = data["sea"]["seed"] + seed_index
        data["noise"]["seed"] = data["noise"]["seed"] + seed_index
    if controller in ("cpd", "ff"):
        # the gains the report was measured on; the designed set needs lag compensation under
        # Jacobi (scenarios/jacobi.toml, components/control/cpd.py)
        data["fmus"]["controller"].setdefault("parameters", {})["gains"] = "previous"
    if variant != "gauss-seidel":
        data["experiment"]["algorithm"] = "jacobi"
    if variant == "jacobi+lag":
        data["fmus"]["controller"].setdefault("parameters", {})["lag_steps"] = lag
    data["name"] = f"{controller}_{case}_{variant.replace('+', '_')}"
    return data


def run_task(task: Dict[str, Any]) -> Dict[str, Any]:
    """One run (a worker's job); never raises."""
    t0 = time.perf_counter()
    try:
        from orchestrator import scenario as sc
        from orchestrator.run import run

        scenario = sc.parse(task["data"], default_name=task["key"], base_dir=SCENARIOS)
        outcome = run(scenario, out_dir=task["out_dir"], quiet=True, figures=False, log=None)
        m = outcome.summary.get("metrics") or {}
        return {**task["meta"], "status": outcome.result.status, "message": outcome.result.message,
                "failed_time": outcome.result.failed_time,
                "rmse": {d: m[d]["rmse"] for d in ("surge", "heave", "pitch") if d in m},
                "pitch_rmse_deg": m.get("pitch", {}).get("rmse_deg"),
                "loss_of_control": m.get("loss_of_control"), "wall_s": time.perf_counter() - t0}
    except Exception as exc:   # noqa: BLE001 - one failed run must not stop the others
        return {**task["meta"], "status": "error", "message": f"{type(exc).__name__}: {exc}",
                "wall_s": time.perf_counter() - t0}


def feedthrough_table(controllers: List[str], case: str) -> Dict[str, Any]:
    """Per FMU, its outputs with direct feedthrough (ModelStructure dependencies) and its
    state outputs; per loop, the Gauss-Seidel order and the visits."""
    from orchestrator import scenario as sc
    from orchestrator.system import build_system

    fmus: Dict[str, Dict[str, Any]] = {}
    orders: Dict[str, Any] = {}
    for controller in controllers:
        scenario = sc.parse(scenario_data(controller, case, "gauss-seidel", 0), base_dir=SCENARIOS)
        system = build_system(scenario, log=None)
        for inst in system.instances.values():
            entry = fmus.setdefault(inst.model_identifier, {"feedthrough": {}, "state": []})
            for port, outs in _ports(inst).items():
                deps = sorted({d.split(".")[0].split("[")[0] for o in outs for d in (o.depends_on or ())})
                if any(o.depends_on for o in outs):
                    entry["feedthrough"][port] = deps
                elif port not in entry["state"]:
                    entry["state"].append(port)
        sched = system.schedule("gauss-seidel")
        orders[controller] = {
            "order": list(sched.order),
            "visits": [f"{v.instance}: " + ", ".join(sorted({_port(o.name) for o in v.outputs})) for v in sched.visits],
            "late": {n: sorted({_port(v.name) for v in late}) for n, late in sched.late.items() if late},
        }
    return {"fmus": fmus, "orders": orders}


def _port(name: str) -> str:
    return name.split(".")[0].split("[")[0]


def _ports(inst) -> Dict[str, list]:
    out: Dict[str, list] = {}
    for v in inst.outputs():
        out.setdefault(_port(v.name), []).append(v)
    return out


def _cell(run: Dict[str, Any]) -> str:
    if run.get("status") != "ok" or "pitch_rmse_deg" not in run or run["pitch_rmse_deg"] is None:
        when = run.get("failed_time")
        return f"**{run.get('status')}**" + ("" if when is None else f" at t = {when:.1f} s")
    r = run["rmse"]
    text = f"{r['surge']:.3f} / {r['heave']:.3f} / {run['pitch_rmse_deg']:.1f}"
    lost = run.get("loss_of_control") or {}
    if lost.get("lost_control"):
        text += f" **lost** ({lost['reason']}, t = {lost['time']:.0f} s)"
    return text


def _change(run: Dict[str, Any], base: Dict[str, Any]) -> str:
    if run.get("status") != "ok" or base.get("status") != "ok":
        return "-"
    parts = [f"{100.0 * (run['rmse'][d] / base['rmse'][d] - 1.0):+.0f}" for d in ("surge", "heave", "pitch")]
    return " / ".join(parts) + " %"


def markdown(results: List[Dict[str, Any]], controllers, cases, lag: int) -> str:
    by = {(r["controller"], r["case"], r["variant"]): r for r in results}
    head = ["controller", "sea", "Gauss-Seidel", "Jacobi", "change", LABELS["jacobi+lag"].format(lag=lag), "change"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in controllers:
        for case in cases:
            gs, jac, comp = (by.get((c, case, v), {"status": "missing"}) for v in VARIANTS)
            lines.append(f"| {CONTROLLERS[c]} | {case} | {_cell(gs)} | {_cell(jac)} | {_change(jac, gs)} | "
                         f"{_cell(comp)} | {_change(comp, gs)} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=list(CONTROLLERS))
    ap.add_argument("--cases", nargs="+", default=["W1", "W2", "W3"])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--lag", type=int, default=2, help="lag_steps of the compensated runs (default 2)")
    ap.add_argument("--seed-index", type=int, default=0,
                    help="i: wave seed 1 + i, noise seed 2 + i, as run i of a study (default 0: the files' seeds)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "jacobi_report")
    args = ap.parse_args(argv)

    from components.fmi import build
    from orchestrator.study import prepare_fmus

    # Built once and copied into <out>/fmus (as a study does), so that an edit of the
    # sources during the runs cannot rebuild them under the workers.
    fmu_paths = prepare_fmus(sorted(build.discover()), args.out, None, log=print)
    tasks = []
    for c in args.controllers:
        for case in args.cases:
            for variant in args.variants:
                key = f"{c}_{case}_{variant.replace('+', '_')}"
                data = scenario_data(c, case, variant, args.lag, args.seed_index)
                for spec in data["fmus"].values():
                    spec["fmu"] = str(fmu_paths[spec["fmu"]])
                tasks.append({"key": key, "data": data,
                              "out_dir": str(args.out / "runs" / key),
                              "meta": {"controller": c, "case": case, "variant": variant, "key": key}})
    tasks.sort(key=lambda t: t["meta"]["controller"] != "nmpc")   # the long runs first
    t0 = time.perf_counter()
    results: List[Dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=max(1, args.workers), mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(run_task, t): t for t in tasks}
        for fut in as_completed(futures):
            r = fut.result()
            results.append(r)
            print(f"[{len(results)}/{len(tasks)}] {r['key']}: {r['status']} ({r['wall_s']:.1f} s) "
                  f"{_cell(r) if r['status'] == 'ok' else r.get('message', '')}", flush=True)
    wall = time.perf_counter() - t0
    structure = feedthrough_table(args.controllers, args.cases[0])
    table = markdown(results, args.controllers, args.cases, args.lag)
    args.out.mkdir(parents=True, exist_ok=True)
    seeds = f"wave seed {1 + args.seed_index}, noise seed {2 + args.seed_index}"
    report = [f"# Jacobi masters: cost and lag compensation\n",
              f"One run per cell ({seeds}), mission RMSE surge / heave (m) / pitch (deg); "
              f"change of the RMSE against Gauss-Seidel. {len(tasks)} runs in {wall:.0f} s on "
              f"{args.workers} worker(s).\n", table, "\n## Feedthrough (ModelStructure)\n"]
    for fmu, e in sorted(structure["fmus"].items()):
        ft = "; ".join(f"{p} <- {', '.join(d)}" for p, d in e["feedthrough"].items()) or "none"
        report.append(f"* {fmu}: feedthrough {ft}; state outputs: {', '.join(e['state']) or 'none'}")
    report.append("\n## Gauss-Seidel order\n")
    for c, o in structure["orders"].items():
        report.append(f"* {CONTROLLERS[c]}: {' -> '.join(o['order'])}; visits: {' | '.join(o['visits'])}; "
                      f"set after all outputs: {o['late']}")
    failures = [r for r in sorted(results, key=lambda r: r["key"]) if r["status"] != "ok"]
    if failures:
        report.append("\n## Runs that did not finish\n")
        report += [f"* {r['key']}: {r.get('message', '')}" for r in failures]
    text = "\n".join(report) + "\n"
    (args.out / "report.md").write_text(text)
    (args.out / "report.json").write_text(json.dumps({"runs": sorted(results, key=lambda r: r["key"]),
                                                      "structure": structure, "wall_s": wall,
                                                      "lag_steps": args.lag}, indent=2))
    print(text)
    return 0 if all(r["status"] == "ok" for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
