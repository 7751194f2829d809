"""``python -m orchestrator describe FMU [--all]``: an FMU's variables with causality, type,
unit, start and description.

FMI 2.0 has scalar variables only, so a port is a family of scalars (``x_hat.x``,
``x_hat.depth``, ...) and a horizon a family of rows (``tau_pred[0].X`` ... ``tau_pred[50].M``:
architecture.md, "Data flow"). By default a family whose members share causality, type and
description is one line, its names, units and starts written as patterns::

    tau_pred[0..50].{X,Z,M}   output  Real  {N,N,N.m}    predicted wave load at t_k + j dt ...

``[0..50]`` is every row from 0 to 50, ``{X,Z,M}`` each label of a row; a unit or start in
braces is per label (the same in every row), and ``(varies)`` when the rows differ. The
outputs' dependencies (``ModelStructure``) are grouped the same way. ``--all`` lists every
scalar on its own line, as the model description has them.
"""
from __future__ import annotations

import re
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

# Column widths of the grouped table (name, causality, type, unit, start): wider cells
# extend their own line.
_WIDTH_CAPS = (34, 9, 7, 14, 14)
_NAME = re.compile(r"^(?P<base>[^.\[\]]+)(?:\[(?P<row>\d+)\])?(?:\.(?P<label>.+))?$")


def _parse(name: str) -> Optional[Tuple[str, Optional[int], Optional[str]]]:
    m = _NAME.match(name)
    if m is None:
        return None
    return m["base"], (int(m["row"]) if m["row"] is not None else None), m["label"]


def _rows_text(rows: Sequence[int]) -> str:
    if len(rows) > 1 and list(rows) == list(range(rows[0], rows[0] + len(rows))):
        return f"[{rows[0]}..{rows[-1]}]"
    return "[" + ",".join(map(str, rows)) + "]"


def _pattern(names: Sequence[str]) -> Optional[Tuple[str, List[Optional[int]], List[Optional[str]]]]:
    """``names`` as one pattern (base, rows, labels) when they are exactly every label of
    every row of one family, in that order (row-major, as the adapter declares them); else
    None."""
    parsed = [_parse(n) for n in names]
    if any(p is None for p in parsed):
        return None
    bases = {p[0] for p in parsed}
    if len(bases) != 1 or len({p[1] is None for p in parsed}) != 1 or len({p[2] is None for p in parsed}) != 1:
        return None
    rows = list(dict.fromkeys(p[1] for p in parsed))
    labels = list(dict.fromkeys(p[2] for p in parsed))
    if [(p[1], p[2]) for p in parsed] != [(r, lab) for r in rows for lab in labels]:
        return None
    return parsed[0][0], rows, labels


def _render(base: str, rows: Sequence[Optional[int]], labels: Sequence[Optional[str]]) -> str:
    text = base
    if rows != [None]:
        text += _rows_text(rows)
    if labels != [None]:
        text += "." + (labels[0] if len(labels) == 1 else "{" + ",".join(labels) + "}")
    return text


def compress(names: Sequence[str]) -> List[str]:
    """Consecutive names of one family as one pattern each (``tau_pred[0..50].{X,Z,M}``,
    ``x_hat.{x,depth,theta}``); names that form no rectangle of rows and labels stay as
    they are."""
    out: List[str] = []
    i = 0
    while i < len(names):
        p = _parse(names[i])
        j = i + 1
        while p is not None and j < len(names) and (_parse(names[j]) or ("",))[0] == p[0]:
            j += 1
        pattern = _pattern(names[i:j])
        out.extend([_render(*pattern)] if pattern else names[i:j])
        i = j
    return out


def _per_label(values: Sequence[str], rows: int, labels: int) -> str:
    """One value for the family, one per label (the same in every row), or "(varies)"."""
    if len(set(values)) == 1:
        return values[0]
    first = list(values[:labels])
    if all(list(values[r * labels:(r + 1) * labels]) == first for r in range(rows)):
        return "{" + ",".join(first) + "}"
    return "(varies)"


def group_rows(variables: Iterable) -> List[Tuple[str, str, str, str, str, str]]:
    """(name, causality, type, unit, start, description) per line: a family of consecutive
    variables with the same base name, causality, type and description is one line."""
    variables = list(variables)
    out = []
    i = 0
    while i < len(variables):
        v = variables[i]
        key = ((_parse(v.name) or (v.name,))[0], v.causality, v.type, v.description)
        j = i + 1
        while j < len(variables):
            w = variables[j]
            if ((_parse(w.name) or (w.name,))[0], w.causality, w.type, w.description) != key:
                break
            j += 1
        members = variables[i:j]
        pattern = _pattern([m.name for m in members]) if len(members) > 1 else None
        if pattern is None:
            out += [_row(m) for m in members]
        else:
            base, rows, labels = pattern
            units = [m.unit or "" for m in members]
            starts = ["" if m.start is None else str(m.start) for m in members]
            out.append((_render(base, rows, labels), v.causality, v.type,
                        _per_label(units, len(rows), len(labels)),
                        _per_label(starts, len(rows), len(labels)), v.description))
        i = j
    return out


def _row(v) -> Tuple[str, str, str, str, str, str]:
    description = v.description
    maximum = getattr(v, "maximum", None)
    bound = None if maximum is None else int(maximum) if v.type == "Integer" else maximum
    if bound is not None and f"<= {bound}" not in description:
        # the bound the FMU refuses a larger value by (components.limits)
        description = f"{description} (at most {bound})" if description else f"at most {bound}"
    return v.name, v.causality, v.type, v.unit or "", "" if v.start is None else str(v.start), description


def dependency_lines(outputs: Iterable, grouped: bool = True) -> List[str]:
    """The outputs' declared dependencies: one line per output, or (grouped) one line per
    set of inputs, naming the outputs that depend on it in compressed form."""
    outputs = [o for o in outputs if o.depends_on]
    if not grouped:
        return [f"{o.name} depends on {', '.join(o.depends_on)}" for o in outputs]
    by_inputs: Dict[Tuple[str, ...], List[str]] = {}
    for o in outputs:
        by_inputs.setdefault(tuple(o.depends_on), []).append(o.name)
    lines = []
    for inputs, names in by_inputs.items():
        verb = "depends" if len(names) == 1 else "depend"
        lines.append(f"{', '.join(compress(names))} {verb} on {', '.join(compress(list(inputs)))}")
    return lines


def lines(inst, path, all_scalars: bool = False) -> List[str]:
    """The text of ``describe`` for an :class:`orchestrator.system.Instance`."""
    md = inst.model_description
    out = [f"{inst.model_identifier} ({path})"]
    if md.description:
        out.append(f"  {md.description}")
    variables = list(inst.variables.values())
    rows = [_row(v) for v in variables] if all_scalars else group_rows(variables)
    head = ("name", "causality", "type", "unit", "start")
    widths = [max(len(r[i]) for r in rows + [head + ("",)]) for i in range(5)]
    if not all_scalars:   # a long pattern pushes its own line only, not the whole table
        widths = [min(w, cap) for w, cap in zip(widths, _WIDTH_CAPS)]
    out.append("  " + "  ".join(h.ljust(w) for h, w in zip(head, widths)) + "  description")
    out += ["  " + "  ".join(c.ljust(w) for c, w in zip(r[:5], widths)) + "  " + r[5] for r in rows]
    out += ["  " + line for line in dependency_lines(inst.outputs(), grouped=not all_scalars)]
    if not all_scalars and len(rows) < len(variables):
        out.append(f"  ({len(variables)} scalar variables in {len(rows)} lines; --all lists each)")
    return out
