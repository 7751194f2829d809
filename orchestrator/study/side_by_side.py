"""Two or more study reports side by side: the paper's claims, the tracking error and power
per cell, the loss-of-control rates and the paired reductions of each study (for example the
same matrix in the "paper" and the "consistent" physics preset, docs/results.md).

    python -m orchestrator.study.side_by_side results/paper results/paper_consistent [--out FILE.md]

Every number is read from each folder's ``report.json`` (written by
:mod:`orchestrator.study.report`); nothing is recomputed, so the tables equal the reports'.
Values are mean ± half-width of the 95 % interval over the seeds; a rate is k/n with its
95 % Wilson interval.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

from .report import _fmt_rate, _table, fmt, fmt_pct

METRICS = (("surge_rmse", "RMSE surge (m)"), ("heave_rmse", "RMSE heave (m)"),
           ("pitch_rmse", "RMSE pitch (deg)"), ("pitch_max", "max pitch (deg)"), ("power", "power (W)"))


class SideBySideError(ValueError):
    pass


def load(folder) -> Dict[str, Any]:
    path = Path(folder) / "report.json"
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise SideBySideError(f"{path}: cannot read the study report ({exc.strerror}); run the study or "
                              f"python -m orchestrator.report {folder}") from None
    except ValueError as exc:
        raise SideBySideError(f"{path}: not a JSON report ({exc})") from None
    doc["folder"] = str(folder)
    return doc


def _name(doc) -> str:
    study = doc["study"]
    return f"{study.get('name', Path(doc['folder']).name)} (M = {study.get('seeds')})"


def _find(rows, **keys) -> Optional[Dict[str, Any]]:
    for r in rows:
        if all(r.get(k) == v for k, v in keys.items()):
            return r
    return None


def markdown(docs: Sequence[Dict[str, Any]]) -> str:
    names = [_name(d) for d in docs]
    L: List[str] = ["# Studies side by side", "",
                    "- " + "\n- ".join(f"{n}: `{d['folder']}`, physics {d['study'].get('physics') or 'paper (default)'}"
                                       for n, d in zip(names, docs)), ""]
    claims = [c["claim"] for c in docs[0].get("claims", [])]
    if claims:
        L += ["## Against the paper (NMPC against FF)", ""]
        rows = []
        for claim in claims:
            row = [claim, f"{_find(docs[0]['claims'], claim=claim)['paper']:+.1f} %"]
            for d in docs:
                c = _find(d.get("claims", []), claim=claim)
                row.append(f"{fmt_pct(c['mean'], c['half'])} ({c['where']}, {c['verdict']})" if c else "-")
            rows.append(row)
        L += _table(["claim", "paper"] + names, rows) + [""]
    cases = docs[0]["study"]["cases"]
    ctrls = list(docs[0]["study"]["controllers"])
    label = {k: v.get("label", k) for k, v in docs[0]["study"]["controllers"].items()}
    L += ["## Tracking error, power and loss of control", ""]
    rows = []
    for case in cases:
        for ctrl in ctrls:
            for n, d in zip(names, docs):
                cells = []
                for metric, _ in METRICS:
                    r = _find(d["results"], controller=ctrl, case=case, metric=metric)
                    cells.append(fmt(r["mean"], r["half"]) if r else "-")
                lc = _find(d.get("loss_of_control", []), controller=ctrl, case=case)
                rows.append([case, label.get(ctrl, ctrl), n] + cells + [_fmt_rate(lc) if lc else "-"])
    L += _table(["case", "controller", "study"] + [h for _, h in METRICS] + ["lost control"], rows) + [""]
    L += ["## Paired reductions, averaged over the cases", "",
          "Reduction of the candidate's error against the baseline's, per seed, averaged over the cases "
          "(position = surge and heave); power: the candidate's increase.", ""]
    rows = []
    for comp in docs[0]["study"].get("compare", []):
        for n, d in zip(names, docs):
            cells = []
            for q in ("position_rmse", "attitude_rmse", "position_max", "attitude_max", "power_increase"):
                r = _find(d["reductions"], candidate=comp["candidate"], baseline=comp["baseline"],
                          case="average", quantity=q)
                cells.append(fmt_pct(r["mean"], r["half"]) if r else "-")
            rows.append([comp.get("label", f"{comp['candidate']} vs {comp['baseline']}"), n] + cells)
    L += _table(["comparison", "study", "RMSE position", "RMSE attitude", "max position", "max attitude",
                 "power"], rows) + [""]
    return "\n".join(L)


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m orchestrator.study.side_by_side", description=__doc__.split("\n")[0])
    p.add_argument("folders", nargs="+", type=Path, help="study output folders (each with report.json)")
    p.add_argument("--out", type=Path, default=None, help="write the markdown here (default: print it)")
    a = p.parse_args(argv)
    try:
        text = markdown([load(f) for f in a.folders])
    except SideBySideError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return emit(text, a.out)


def emit(text: str, out: Optional[Path]) -> int:
    """Write the markdown ``text`` to ``out``, or print it; the command's exit status 0."""
    if out:
        out.write_text(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
