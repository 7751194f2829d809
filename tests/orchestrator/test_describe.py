"""``describe``: a family of scalars on one line (orchestrator.describe), checked against the
model description read by FMPy directly and expanded by an independent parser; ``--all``
lists every scalar once."""
import itertools
import re

from fmpy import read_model_description

from orchestrator import cli, describe


def expand(pattern: str):
    """Every name a pattern stands for: ``a[0..2].{x,y}`` -> a[0].x, a[0].y, a[1].x, ...
    (a second reading of the notation, by regular expressions and a cartesian product)."""
    parts = re.split(r"(\[[^\]]*\]|\{[^}]*\})", pattern)
    choices = []
    for part in parts:
        if part.startswith("[") and ".." in part:
            a, b = map(int, part[1:-1].split(".."))
            choices.append([f"[{i}]" for i in range(a, b + 1)])
        elif part.startswith("[") and "," in part:
            choices.append([f"[{i}]" for i in part[1:-1].split(",")])
        elif part.startswith("{"):
            choices.append(part[1:-1].split(","))
        else:
            choices.append([part])
    return ["".join(c) for c in itertools.product(*choices)]


def test_compress_makes_one_pattern_of_a_rectangle_and_leaves_the_rest():
    rows = [f"h[{i}].{lab}" for i in range(4) for lab in ("X", "Z", "M")]
    assert describe.compress(rows) == ["h[0..3].{X,Z,M}"]
    assert describe.compress(["p.x", "p.depth", "q"]) == ["p.{x,depth}", "q"]
    assert describe.compress(["h[0].X", "h[2].X", "h[5].X"]) == ["h[0,2,5].X"]
    ragged = ["h[0].X", "h[0].Z", "h[1].X"]           # row 1 lacks Z: no rectangle
    assert describe.compress(ragged) == ragged
    for names in (rows, ragged, ["h[1].X", "h[0].X"], ["a", "b.c", "b[0].c", "b[1].c"]):
        assert [n for p in describe.compress(names) for n in expand(p)] == names


def _table(out: str):
    """name -> (causality, type, unit, start, description) of describe's table lines."""
    lines = out.splitlines()
    head = next(i for i, line in enumerate(lines) if line.split()[:2] == ["name", "causality"])
    rows = {}
    for line in lines[head + 1:]:
        cells = line.split()
        if len(cells) < 3 or cells[1] not in ("parameter", "input", "output", "local", "calculatedParameter"):
            continue
        rows[cells[0]] = cells
    return rows


def test_describe_groups_the_dswp_horizon_and_lists_every_scalar_once(project_fmu_dir, capsys):
    path = project_fmu_dir / "DSWP.fmu"
    md = read_model_description(str(path))
    assert cli.main(["describe", str(path)]) == 0
    out = capsys.readouterr().out
    rows = _table(out)
    assert "tau_pred[0..50].{X,Z,M}" in rows
    tau = rows["tau_pred[0..50].{X,Z,M}"]
    assert tau[1:4] == ["output", "Real", "{N,N,N.m}"]
    assert "predicted wave load" in " ".join(tau[4:])
    # every scalar of the model description exactly once, in its order, with its unit
    names = [n for pattern in rows for n in expand(pattern)]
    assert names == [v.name for v in md.modelVariables]
    units = {v.name: v.declaredType.unit if v.unit is None and v.declaredType else v.unit or ""
             for v in md.modelVariables}
    for pattern, cells in rows.items():
        members = expand(pattern)
        unit = cells[3] if cells[3] not in ("parameter", "input", "output") else ""
        if cells[2] == "Real" and unit:
            per = expand(unit) if unit.startswith("{") else [unit]
            labels = len(per)
            assert [units[m] for m in members] == [per[i % labels] for i in range(len(members))], pattern
    assert len(out.splitlines()) < 0.1 * len(md.modelVariables)
    # the 153 tau_pred outputs' dependencies: one line
    dep = [line for line in out.splitlines() if "tau_pred[0..50].{X,Z,M}" in line and " on " in line]
    assert len(dep) == 1 and "x_hat.{x,depth,theta,u,w,q}" in dep[0]


def test_describe_all_lists_each_scalar_on_its_own_line(project_fmu_dir, capsys):
    path = project_fmu_dir / "DSWP.fmu"
    md = read_model_description(str(path))
    assert cli.main(["describe", str(path), "--all"]) == 0
    rows = _table(capsys.readouterr().out)
    assert list(rows) == [v.name for v in md.modelVariables]
    assert rows["tau_pred[50].M"][1:4] == ["output", "Real", "N.m"]


def test_describe_states_each_bounded_parameters_maximum_as_the_model_description_declares_it(
        project_fmu_dir, capsys):
    # FMPy's own reading of the max attribute, not the master's
    for name in ("NMPC", "DSWP", "WaveField"):
        path = project_fmu_dir / f"{name}.fmu"
        bounded = {v.name: v for v in read_model_description(str(path)).modelVariables
                   if v.causality == "parameter" and v.max is not None}
        assert bounded, name
        assert cli.main(["describe", str(path)]) == 0
        rows = _table(capsys.readouterr().out)
        for var, v in bounded.items():
            bound = int(v.max) if v.type == "Integer" else float(v.max)
            text = " ".join(rows[var][4:])
            assert f"at most {bound}" in text or f"<= {bound}" in text, (name, var, text)
