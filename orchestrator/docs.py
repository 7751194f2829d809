"""The generated reference pages of the documentation site: ``python -m orchestrator.docs``
writes them into the checkout's ``docs/reference/``, and ``tests/docs/test_reference.py``
fails when a committed page is not what this module makes of the code today.

* ``scenario.md``: every key of a scenario file and of a study file (type, default, unit,
  meaning), from the parsers' own declarations (:mod:`orchestrator.keys`);
* ``fmus.md``: each FMU's variables, read from the model descriptions of the FMUs as built
  (families grouped as ``python -m orchestrator describe`` groups them,
  :mod:`orchestrator.describe`), and its outputs' dependencies.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Dict, List, Optional

PAGES = ("scenario.md", "fmus.md")


def _cell(text: str) -> str:
    """Text for a table cell: no line break, ``|`` escaped, and ``<`` so that ``<instance>``
    shows instead of being taken for an HTML tag."""
    return str(text).replace("|", "\\|").replace("\n", " ").replace("<", "&lt;")


def _code(text: str) -> str:
    return f"`{text}`" if text else ""


def _section_title(section: str) -> str:
    if not section:
        return "Top level"
    if section.endswith("[]"):
        return f"`[[{section[:-2]}]]`"
    return f"`[{section}]`"


def _key_tables(keys) -> List[str]:
    from .keys import sections

    by_path = {key.path: key for key in keys}
    out: List[str] = []
    for section, names in sections(keys).items():
        out += [f"### {_section_title(section)}", "",
                "| key | type | default | unit | meaning |", "|---|---|---|---|---|"]
        for name in names:
            key = by_path[f"{section}.{name}" if section else name]
            default = key.default_text()
            default = _cell(default) if key.default_doc else _code(default)
            out.append(f"| `{key.name}` | {key.type_text()} | {default} | {_cell(key.unit)} | {_cell(key.meaning)} |")
        out.append("")
    return out


def scenario_page() -> str:
    """docs/reference/scenario.md: the declarations of orchestrator.keys as tables."""
    from .keys import SCENARIO_KEYS, STUDY_KEYS

    out = [
        "# Scenario and study keys",
        "",
        "Generated from the parsers' own declarations (`orchestrator/keys.py`, by",
        "`python -m orchestrator.docs`; a test fails when this page is not what they declare). A key",
        "absent from a file takes its default; a value of the wrong type, out of range or not one of",
        "the choices is refused with an error naming the key, before any FMU loads (exit status 2).",
        "Every scenario file of `scenarios/` is an example.",
        "",
        "## Scenario files",
        "",
    ]
    out += _key_tables(SCENARIO_KEYS)
    out += [
        "## Study files",
        "",
        "A file with a `[study]` table is a study (`python -m orchestrator run STUDY` or",
        "`python -m orchestrator.study STUDY`, [run a study](../guide/studies.md)); its runs are",
        "scenario files, with `[study.experiment]` and `[study.physics]` taking the scenario keys",
        "of `[experiment]` and `[physics]` above.",
        "",
    ]
    out += _key_tables(STUDY_KEYS)
    return "\n".join(out)


def _dependency_item(line: str) -> str:
    """``a, b depend on c, d`` (a line of :func:`orchestrator.describe.dependency_lines`) as a
    list item with each pattern in code (a pattern's own commas have no space after them)."""
    for verb in (" depends on ", " depend on "):
        if verb in line:
            outputs, inputs = line.split(verb, 1)
            return "- " + ", ".join(map(_code, outputs.split(", "))) + verb + ", ".join(map(_code, inputs.split(", ")))
    return f"- {_cell(line)}"


def fmus_page(fmu_dir: Optional[Path] = None) -> str:
    """docs/reference/fmus.md: every FMU the package builds (building what is stale)."""
    from components.fmi import build
    from .describe import dependency_lines, group_rows
    from .system import read_instance

    paths = build.ensure_built(dest=fmu_dir, log=None)
    out: List[str] = [
        "# The FMUs' variables",
        "",
        "Generated from the model descriptions of the FMUs as built (`python -m orchestrator.docs`;",
        "a test fails when this page is not what the FMUs declare). A family of scalars is one line,",
        "as `python -m orchestrator describe FMU` shows it (`--all` lists every scalar):",
        "`tau_pred[0..50].{X,Z,M}` is every row from 0 to 50 and each label of a row; a unit or start",
        "in braces is per label, the same in every row, and `(varies)` when the rows differ.",
        "Units are SI (architecture.md, \"Conventions\"); parameters are set before initialisation.",
        "",
    ]
    for name in sorted(paths):
        inst = read_instance(name, name, paths[name])
        md = inst.model_description
        cs, de = md.coSimulation, md.defaultExperiment
        out += [f"## {name}", ""]
        if md.description:
            out += [_cell(md.description), ""]
        facts = []
        if de is not None:
            facts.append(f"default experiment {de.startTime} to {de.stopTime} s in steps of {de.stepSize} s")
        facts.append("any communication step" if cs.canHandleVariableCommunicationStepSize
                     else "one fixed communication step (its `dt`)")
        facts.append(f"{len(inst.variables)} scalar variables")
        out += ["; ".join(facts).capitalize() + ".", ""]
        out += ["| name | causality | type | unit | start | description |", "|---|---|---|---|---|---|"]
        for row in group_rows(inst.variables.values()):
            nm, causality, typ, unit, start, description = row
            out.append(f"| {_code(_cell(nm))} | {causality} | {typ} | {_cell(unit)} | {_cell(start)} | {_cell(description)} |")
        deps = dependency_lines(inst.outputs())
        if deps:
            out += ["", "Dependencies of the outputs (`ModelStructure`):", ""]
            out += [_dependency_item(line) for line in deps]
        out.append("")
    return "\n".join(out)


def pages(fmu_dir: Optional[Path] = None) -> Dict[str, str]:
    """Every generated page, by file name in docs/reference/."""
    return {"scenario.md": scenario_page(), "fmus.md": fmus_page(fmu_dir)}


def reference_dir() -> Path:
    """docs/reference/ of the checkout this package runs from."""
    import components

    root = Path(components.__file__).resolve().parent.parent
    if not (root / "pyproject.toml").is_file():
        raise SystemExit(f"error: {root} is not a checkout of the repository: the pages are written into its docs/")
    return root / "docs" / "reference"


def main(argv: Optional[List[str]] = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m orchestrator.docs",
                                description="Write the generated reference pages into docs/reference/.")
    p.add_argument("--fmu-dir", type=Path, default=None, help="where the FMUs are built (default fmus/)")
    args = p.parse_args(argv)
    folder = reference_dir()
    for name, text in pages(args.fmu_dir).items():
        path = folder / name
        old = path.read_text() if path.exists() else None
        if old != text:
            path.write_text(text)
        print(f"{path}: {'unchanged' if old == text else 'written'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
