"""docs/reliability.md names a test for every row: each named test exists."""
import re

from .conftest import ROOT


def test_every_test_the_reliability_table_names_exists():
    doc = (ROOT / "docs" / "reliability.md").read_text()
    named = set(re.findall(r"`(?:[\w/.]+::)?(test_\w+)(?![\w.])", doc))
    assert len(named) > 30
    defined = set()
    for path in (ROOT / "tests").rglob("*.py"):
        defined |= set(re.findall(r"^\s*def (test_\w+)", path.read_text(), flags=re.M))
    prefixes = {n for n in named if n.endswith("_")}      # "test_without_a_working_compiler_…"
    missing = {n for n in named - prefixes if n not in defined}
    missing |= {p for p in prefixes if not any(d.startswith(p) for d in defined)}
    assert not missing
