"""docs/choices.md: every row of a table with a "where" column names at least one file of the
repository, and every file it names exists (a bare name such as `integrate.py` lives in the
folder of the path before it in the same cell; `scenarios/ff_W*.toml` is a pattern)."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "choices.md"
SUFFIXES = (".py", ".toml", ".md", ".csv", ".c", ".json", ".txt", ".png", ".yml")
PATH = re.compile(r"`([\w./*-]+)`|(?<![\w`/])((?:docs|components|orchestrator|scenarios|benchmarks|tests)/[\w./*-]+)")


def rows_with_where():
    """(line number, cells, header width) of every body row of a table whose last header cell
    is "where"."""
    lines = DOC.read_text().splitlines()
    out, where, width = [], False, 0
    for i, line in enumerate(lines, 1):
        if not line.startswith("|"):
            where = False
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if i >= 2 and not lines[i - 2].startswith("|"):       # a header row
            where, width = cells[-1] == "where", len(cells)
        elif where and not set(line) <= set("|- "):
            out.append((i, cells, width))
    return out


def named_files(cell):
    """The files a "where" cell names, resolved against the repository root."""
    files, folder = [], None
    for a, b in PATH.findall(cell):
        token = (a or b).rstrip(".,")
        if not token.endswith(SUFFIXES):
            continue
        if "/" in token:
            folder = Path(token).parent
            files.append((token, ROOT / token))
        elif folder is not None:
            files.append((token, ROOT / folder / token))
        else:
            files.append((token, ROOT / token))
    return files


def test_every_choice_row_names_files_that_exist():
    rows = rows_with_where()
    assert len(rows) > 50          # the tables of every section
    problems = []
    for line, cells, width in rows:
        if len(cells) != width:         # a stray "|" in a cell breaks the table
            problems.append(f"line {line}: {len(cells)} cells under a header of {width}")
        files = named_files(cells[-1])
        if not files:
            problems.append(f"line {line}: names no file ({cells[0]!r}: {cells[-1]!r})")
        for token, path in files:
            if not (list(path.parent.glob(path.name)) if "*" in path.name else path.is_file()):
                problems.append(f"line {line}: {token} does not exist ({cells[0]!r})")
    assert not problems, "\n".join(problems)


def test_the_check_finds_a_missing_file_and_a_row_without_one():
    assert named_files("`components/vehicle/model.py`, `integrate.py`")[1][1] == (
        ROOT / "components" / "vehicle" / "integrate.py")
    assert named_files("the paper's wording") == []
    assert not (ROOT / named_files("`components/nowhere.py`")[0][0]).is_file()
