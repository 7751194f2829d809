"""Arms of different studies compared run by run, paired by seed: the same statistics as a
study's own report (:func:`orchestrator.study.report.analyse`) over controllers taken from
several study folders, for a comparison that no single study holds (a new arm against
another study's runs made with the same code for that arm, e.g. the DSWP's preview_from or
the authors' gains against the 30-seed studies' arms, docs/results.md).

    python -m orchestrator.study.paired --arm nmpc=results/paper:nmpc \\
        --arm ff=results/paper_authors_gains:ff_authors --compare nmpc:ff [--out FILE.md]

``--arm NAME=FOLDER:CONTROLLER`` takes the runs of CONTROLLER in the study FOLDER under the
name NAME (arms named ``nmpc`` and ``ff`` with a comparison nmpc:ff also give the paper's
claims); ``--compare CANDIDATE:BASELINE`` (repeatable) the paired reductions. Runs are paired
by seed index; every pair must share the case, the sea and noise seeds and the mission window,
or the command refuses (exit status 2), naming the runs. Only the cases every arm has are
used. Nothing is rerun: each run's numbers are its summary.json's, as in the study report.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

from .report import _fmt_rate, _table, analyse, fmt, fmt_pct
from .results import Run, find, load_runs
from .side_by_side import emit


class PairedError(ValueError):
    pass


def _window(run: Run) -> Optional[Tuple[float, float]]:
    try:
        e = json.loads((run.folder / "summary.json").read_text()).get("experiment", {})
    except (OSError, ValueError):
        return None
    return (e.get("warmup"), e.get("stop"))


def collect(arms: Sequence[Tuple[str, Path, str]]) -> Tuple[Dict[str, Any], List[Run]]:
    """A manifest (cases, controllers = the arms) and the arms' runs, renamed to the arms."""
    runs: List[Run] = []
    controllers: Dict[str, Dict[str, Any]] = {}
    cases: Optional[List[str]] = None
    seeds = {}
    for name, folder, controller in arms:
        if name in controllers:
            raise PairedError(f"arm {name!r} given twice")
        try:
            manifest, found = load_runs(folder)
        except (OSError, ValueError) as exc:
            raise PairedError(f"{folder}: not a study folder with a readable study.json ({exc})") from None
        if controller not in manifest["controllers"]:
            raise PairedError(f"{folder}: study {manifest['name']!r} has no controller {controller!r}; "
                              f"its controllers: {sorted(manifest['controllers'])}")
        spec = manifest["controllers"][controller]
        controllers[name] = {"label": f"{spec.get('label') or controller} ({manifest['name']})",
                             "scenario": spec.get("scenario"), "study": manifest["name"], "folder": str(folder),
                             "controller": controller, "physics": {**(manifest.get("physics") or {}),
                                                                   **(spec.get("physics") or {})},
                             "parameters": spec.get("parameters") or {}}
        mine = [dataclasses.replace(r, controller=name) for r in found if r.controller == controller]
        have = [c for c in manifest["cases"] if any(r.case == c for r in mine)]
        cases = have if cases is None else [c for c in cases if c in have]
        seeds[name] = len({r.seed_index for r in mine})
        runs += mine
    if not cases:
        raise PairedError("the arms have no case in common")
    labels = [c["label"] for c in controllers.values()]
    for name, c in controllers.items():     # two arms of the same label: say which is which
        if labels.count(c["label"]) > 1:
            c["label"] = f"{name}: {c['label']}"
    return {"cases": cases, "controllers": controllers, "seeds": seeds}, runs


def check_pairs(runs: Sequence[Run], compare: Sequence[Dict[str, str]]) -> None:
    """Each pair of runs (same case and seed index) of a comparison shares its seeds and
    mission window."""
    index = {(r.controller, r.case, r.seed_index): r for r in runs}
    for comp in compare:
        for (ctrl, case, i), c in index.items():
            if ctrl != comp["candidate"]:
                continue
            b = index.get((comp["baseline"], case, i))
            if b is None:
                continue
            if (c.sea_seed, c.noise_seed) != (b.sea_seed, b.noise_seed):
                raise PairedError(f"{c.folder} and {b.folder} are not a pair: sea/noise seeds "
                                  f"{c.sea_seed}/{c.noise_seed} against {b.sea_seed}/{b.noise_seed}")
            if c.ok and b.ok and _window(c) != _window(b):
                raise PairedError(f"{c.folder} and {b.folder} are not a pair: mission windows "
                                  f"{_window(c)} against {_window(b)}")


def markdown(manifest: Dict[str, Any], analysis: Dict[str, Any]) -> str:
    cases, ctrls = manifest["cases"], manifest["controllers"]
    L = ["# Arms of several studies, paired by seed", ""]
    def pairs(table):
        return ", ".join(f"{k} = {v}" for k, v in table.items())
    L += [f"- `{n}`: {c['controller']} of `{c['folder']}` (study {c['study']}; physics "
          f"{pairs(c['physics']) or 'paper (default)'}; parameters "
          f"{pairs({f'{i}.{k}': v for i, t in c['parameters'].items() for k, v in t.items()}) or 'none'})"
          for n, c in ctrls.items()]
    L += ["", "## Tracking error, power and loss of control", ""]
    rows = []
    for case in cases:
        for ctrl in ctrls:
            cells = []
            for metric in ("surge_rmse", "heave_rmse", "pitch_rmse", "pitch_max", "power"):
                r = find(analysis["results"], controller=ctrl, case=case, metric=metric)
                cells.append(fmt(r["mean"], r["half"]))
            lc = find(analysis["loss_of_control"], controller=ctrl, case=case)
            rows.append([case, ctrls[ctrl]["label"]] + cells + [_fmt_rate(lc)])
    L += _table(["case", "arm", "RMSE surge (m)", "RMSE heave (m)", "RMSE pitch (deg)", "max pitch (deg)",
                 "power (W)", "lost control"], rows) + [""]
    reds = analysis["reductions"]
    comps = sorted({(r["candidate"], r["baseline"], r["label"]) for r in reds}, key=lambda c: c[2])
    if comps:
        L += ["## Paired reductions", "", "100 (1 - candidate / baseline) per seed, mean ± 95 % interval; "
              "power: the candidate's increase; 'average': per seed, the mean over the cases.", ""]
        rows = []
        for c, b, label in comps:
            for case in list(cases) + ["average"]:
                cells = []
                for q in ("surge_rmse", "heave_rmse", "pitch_rmse", "surge_max", "heave_max", "pitch_max",
                          "power_increase"):
                    r = find(reds, candidate=c, baseline=b, case=case, quantity=q)
                    cells.append(fmt_pct(r["mean"], r["half"]) if r else "-")
                rows.append([label, case] + cells)
        L += _table(["comparison", "case", "RMSE surge", "RMSE heave", "RMSE pitch", "max surge", "max heave",
                     "max pitch", "power increase"], rows) + [""]
        rows = []
        for c, b, label in comps:
            cells = []
            for q in ("position_rmse", "attitude_rmse", "position_max", "attitude_max"):
                r = find(reds, candidate=c, baseline=b, case="average", quantity=q)
                cells.append(fmt_pct(r["mean"], r["half"]) if r else "-")
            rows.append([label] + cells)
        L += _table(["comparison", "RMSE position", "RMSE attitude", "max position", "max attitude"], rows) + [""]
    if analysis["claims"]:
        L += ["## Against the paper (arm nmpc against arm ff)", ""]
        L += _table(["claim", "paper", "ours", "seeds", "where", "verdict"],
                    [[c["claim"], f"{c['paper']:+.1f} %", fmt_pct(c["mean"], c["half"]), str(c["n"]), c["where"],
                      c["verdict"]] for c in analysis["claims"]]) + [""]
    return "\n".join(L)


def paired(arms: Sequence[Tuple[str, Path, str]], compare: Sequence[Tuple[str, str]]) -> Tuple[str, Dict[str, Any]]:
    """The markdown and the analysis (:func:`orchestrator.study.report.analyse`) of ``arms``
    (name, study folder, controller) with the comparisons (candidate, baseline)."""
    manifest, runs = collect(arms)
    comps = []
    for c, b in compare:
        for n in (c, b):
            if n not in manifest["controllers"]:
                raise PairedError(f"--compare names {n!r}, which is no arm; arms: {sorted(manifest['controllers'])}")
        comps.append({"candidate": c, "baseline": b,
                      "label": f"{manifest['controllers'][c]['label']} vs {manifest['controllers'][b]['label']}"})
    check_pairs(runs, comps)
    analysis = analyse({**manifest, "compare": comps}, runs)
    return markdown(manifest, analysis), analysis


def _arm(text: str) -> Tuple[str, Path, str]:
    name, eq, rest = text.partition("=")
    folder, colon, controller = rest.rpartition(":")
    if not (eq and colon and name and folder and controller):
        raise argparse.ArgumentTypeError(f"an arm is NAME=FOLDER:CONTROLLER, got {text!r}")
    return name, Path(folder), controller


def _pair(text: str) -> Tuple[str, str]:
    c, colon, b = text.partition(":")
    if not (colon and c and b):
        raise argparse.ArgumentTypeError(f"a comparison is CANDIDATE:BASELINE, got {text!r}")
    return c, b


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m orchestrator.study.paired", description=__doc__.split("\n")[0])
    p.add_argument("--arm", type=_arm, action="append", required=True, help="NAME=FOLDER:CONTROLLER")
    p.add_argument("--compare", type=_pair, action="append", default=[], help="CANDIDATE:BASELINE")
    p.add_argument("--out", type=Path, help="write the markdown here (default: print it)")
    a = p.parse_args(argv)
    try:
        text, _ = paired(a.arm, a.compare)
    except PairedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return emit(text, a.out)


if __name__ == "__main__":
    raise SystemExit(main())
