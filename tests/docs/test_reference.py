"""The generated reference pages are what the code declares today: each committed page equals
what ``python -m orchestrator.docs`` makes now; the scenario page, read back, has a row for
every key that the repository's own scenario and study files use; the FMU page, read back,
names every scalar variable of every FMU exactly once with its unit."""
from __future__ import annotations

import itertools
import re
import tomllib

import pytest

from components.fmi import build
from orchestrator import docs
from orchestrator.system import read_instance

from .pages import DOCS, ROOT

FMUS_PAGE = DOCS / "reference" / "fmus.md"
SCENARIO_PAGE = DOCS / "reference" / "scenario.md"


def test_the_scenario_page_is_what_the_parsers_declare():
    assert SCENARIO_PAGE.read_text() == docs.scenario_page(), \
        "docs/reference/scenario.md is stale: python -m orchestrator.docs writes it"


def _page_keys():
    """{"scenario" | "study": {key path}} as the page lists them (read back from its headings
    and rows, "[fmus.<instance>]" / "[[connections]]" as sections)."""
    found = {"scenario": set(), "study": set()}
    part, section = None, ""
    for line in SCENARIO_PAGE.read_text().splitlines():
        if line == "## Scenario files":
            part = "scenario"
        elif line == "## Study files":
            part = "study"
        elif line.startswith("### "):
            title = line[4:].strip("`")
            section = "" if title == "Top level" else (
                title[2:-2] + "[]" if title.startswith("[[") else title[1:-1])
        elif part and line.startswith("| `"):
            name = line.split("`")[1]
            found[part].add(f"{section}.{name}" if section else name)
    return found


def _file_keys(data, section=""):
    """The key paths a TOML file uses, instance names and array entries generalised as the
    declarations write them (fmus.waves.fmu -> fmus.<instance>.fmu)."""
    for name, value in data.items():
        path = f"{section}.{name}" if section else name
        general = {"fmus": "fmus.<instance>", "study.controllers": "study.controllers.<name>"}.get(section)
        if general is not None and isinstance(value, dict):
            yield from _file_keys(value, general)
        elif isinstance(value, dict) and path not in ("fmus.<instance>.parameters", "physics.predictor",
                                                      "study.controllers.<name>.parameters",
                                                      "study.controllers.<name>.physics"):
            yield from _file_keys(value, path)          # a section: its keys
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for entry in value:
                yield from _file_keys(entry, f"{path}[]")
        else:
            yield path


def test_the_scenario_page_has_every_key_the_repositorys_files_use():
    listed = _page_keys()
    files = sorted((ROOT / "scenarios").glob("*.toml"))
    assert len(files) > 10
    missing = []
    for path in files:
        data = tomllib.loads(path.read_text())
        part = "study" if "study" in data else "scenario"
        for key in _file_keys(data):
            top = key.split(".")[0].split("[")[0]
            if part == "study" and top not in ("name", "description", "study"):
                continue                   # a study file's other tables are not the study's keys
            if part == "study" and key.startswith(("study.experiment.", "study.physics.")):
                key = key[len("study."):]   # the scenario's keys, as the page says
                part_of_key = "scenario"
            else:
                part_of_key = part
            if key not in listed[part_of_key] and not any(key.startswith(k + ".") for k in listed[part_of_key]):
                missing.append(f"{path.name}: {key}")
    assert not missing, "keys used in scenarios/ that the reference does not list:\n" + "\n".join(missing)


@pytest.fixture(scope="module")
def fmu_paths():
    return build.ensure_built(log=None)


def test_the_fmus_page_is_what_the_fmus_declare(fmu_paths):
    assert FMUS_PAGE.read_text() == docs.fmus_page(), \
        "docs/reference/fmus.md is stale: python -m orchestrator.docs writes it"


def _expand(pattern: str):
    """``tau_pred[0..2].{X,Z}`` -> tau_pred[0].X, tau_pred[0].Z, tau_pred[1].X, ... (the
    notation the page states; written here apart from orchestrator.describe)."""
    m = re.fullmatch(r"(?P<base>[^.\[\]]+)(?:\[(?P<rows>[^\]]+)\])?(?:\.(?P<labels>.+))?", pattern)
    rows = [None]
    if m["rows"]:
        rows = []
        for part in m["rows"].split(","):
            lo, _, hi = part.partition("..")
            rows += range(int(lo), int(hi or lo) + 1)
    labels = [None]
    if m["labels"]:
        labels = m["labels"][1:-1].split(",") if m["labels"].startswith("{") else [m["labels"]]
    return [m["base"] + ("" if r is None else f"[{r}]") + ("" if lab is None else f".{lab}")
            for r, lab in itertools.product(rows, labels)]


def _page_sections():
    sections, current = {}, None
    for line in FMUS_PAGE.read_text().splitlines():
        if line.startswith("## "):
            current = sections.setdefault(line[3:].strip(), [])
        elif current is not None and line.startswith("| `"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            current.append(cells)
    return sections


def test_the_fmus_page_names_every_scalar_once_with_its_unit(fmu_paths):
    sections = _page_sections()
    assert sorted(sections) == sorted(fmu_paths)
    for name, path in fmu_paths.items():
        variables = read_instance(name, name, path).variables
        listed = []
        for cells in sections[name]:
            names = _expand(cells[0].strip("`"))
            listed += names
            unit = cells[3]
            units = unit[1:-1].split(",") if unit.startswith("{") else [unit]
            if unit != "(varies)":
                for i, n in enumerate(names):
                    assert (variables[n].unit or "") == units[i % len(units)], (name, n)
        assert listed == list(variables), f"{name}: the page's rows are not the model description's variables"
