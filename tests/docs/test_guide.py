"""Every ``bash`` block of every guide page (``docs/guide/*.md``) runs and exits 0.

The blocks of a page run in order, each in a fresh ``bash -e -o pipefail``, in one temporary
folder per page that holds a copy of the repository (``components/`` and ``fmus/`` linked, so
the session's built FMUs are used and nothing is rebuilt), so the commands run as typed from
the repository's root while ``results/`` and every other file they write stay out of the
checkout. Each block is its own test case (``page.md:LINE``); selecting one runs the blocks
before it on its page first. Markers, HTML comments on the lines before a block
(docs/guide/index.md, "Writing a guide page"):

* ``<!-- guide: skip WHY -->``: not run, reported as skipped with WHY;
* ``<!-- guide: replace "TEXT" "CHEAPER" -->``: run with TEXT replaced by CHEAPER (a shorter
  mission, fewer seeds); TEXT must occur in the block.
"""
from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import pytest

from .pages import DOCS, ROOT, CodeBlock, read

GUIDE = DOCS / "guide"
TIMEOUT = 600                     # s, one block
LINKED = ("components", "fmus")   # shared with the checkout: the package the FMUs are built from, and the FMUs
NOT_COPIED = {".git", ".venv", "results", "site", "build", ".pytest_cache", "__pycache__", *LINKED}


@dataclass
class Step:
    page: Path
    block: CodeBlock
    skip: Optional[str]           # why it is not run
    command: str                  # the block's text with its replacements made

    @property
    def id(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.block.line}"


def parse_markers(block: CodeBlock) -> Tuple[Optional[str], List[Tuple[str, str]]]:
    """(skip reason or None, replacements) of a block; a malformed marker raises ValueError."""
    skip, replacements = None, []
    for marker in block.markers:
        kind, _, rest = marker.partition(" ")
        if kind == "skip":
            if not rest.strip():
                raise ValueError("`guide: skip` needs a reason")
            skip = rest.strip()
        elif kind == "replace":
            args = shlex.split(rest)
            if len(args) != 2:
                raise ValueError(f'`guide: replace "TEXT" "CHEAPER"` takes two quoted strings, got {rest!r}')
            replacements.append((args[0], args[1]))
        else:
            raise ValueError(f"unknown guide marker {kind!r} (skip, replace)")
    return skip, replacements


def steps(page: Path) -> List[Step]:
    out = []
    for block in read(page).blocks:
        if block.language not in ("bash", "sh", "shell"):
            continue
        skip, replacements = parse_markers(block)
        command = block.text
        for text, cheaper in replacements:
            if text not in command:
                raise ValueError(f"{page.name}:{block.line}: replace {text!r}: not in the block")
            command = command.replace(text, cheaper)
        out.append(Step(page, block, skip, command))
    return out


def guide_pages() -> List[Path]:
    return sorted(GUIDE.glob("*.md"))


def _all_steps() -> List[Step]:
    return [s for page in guide_pages() for s in steps(page)]


# ---------------------------------------------------------------- the checks of the pages alone
@pytest.mark.parametrize("page", guide_pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_guide_blocks_are_commands_with_valid_markers(page):
    for step in steps(page):        # raises on a malformed marker or a replace that finds nothing
        # A synopsis ("run SCENARIO [--out DIR]") cannot run: it belongs in a text block.
        synopsis = re.search(r"\[--[\w-]+", step.block.text)
        if synopsis and step.skip is None:
            pytest.fail(f"{step.id}: {synopsis.group(0)!r} looks like a placeholder: write a "
                        f"synopsis as a `text` block, or mark the block `<!-- guide: skip WHY -->`")


def test_the_markers_are_read_as_documented(tmp_path):
    block = CodeBlock("bash", "python -m orchestrator.study scenarios/paper.toml --seeds 30\n", 3,
                      ['replace "--seeds 30" "--seeds 1 --stop 310"'])
    assert parse_markers(block) == (None, [("--seeds 30", "--seeds 1 --stop 310")])
    assert parse_markers(CodeBlock("bash", "dask scheduler\n", 3, ["skip needs a cluster"]))[0] == "needs a cluster"
    for bad in (["skip"], ["replace --seeds"], ["run fast"]):
        with pytest.raises(ValueError):
            parse_markers(CodeBlock("bash", "x\n", 1, bad))
    # and through a page, with the comment on the line before the fence
    text = ("# Example\n\n<!-- guide: replace \"--seeds 30\" \"--seeds 1\" -->\n```bash\n"
            "python -m orchestrator.study scenarios/paper.toml --seeds 30\n```\n\n"
            "<!-- guide: skip a cluster -->\n\n```bash\ndask scheduler\n```\n\n"
            "<!-- guide: skip stale -->\nNot a block: the marker above is dropped.\n\n```bash\nls\n```\n")
    (tmp_path / "example.md").write_text(text)
    got = [(s.skip, s.command) for s in steps(tmp_path / "example.md")]
    assert got == [(None, "python -m orchestrator.study scenarios/paper.toml --seeds 1\n"),
                   ("a cluster", "dask scheduler\n"), (None, "ls\n")]


# ---------------------------------------------------------------- running them
def _workspace(tmp_root: Path) -> Path:
    """A copy of the repository with the package and the FMU folder linked."""
    work = tmp_root / "repo"
    shutil.copytree(ROOT, work, ignore=lambda folder, names: [
        n for n in names if n in NOT_COPIED or n.endswith((".pyc", ".fmu"))])
    for name in LINKED:
        (work / name).symlink_to(ROOT / name, target_is_directory=True)
    return work


def _env() -> Dict[str, str]:
    env = dict(os.environ)
    # the python of this test session first: `python`, `fmpy`, `dask` are this environment's
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["MPLBACKEND"] = "Agg"
    env.pop("PYTHONPATH", None)
    return env


_done: Dict[Path, Tuple[Path, int]] = {}   # page -> (workspace, blocks already run)


@pytest.fixture(scope="session")
def built_fmus():
    from components.fmi import build
    return build.ensure_built(log=None)


@pytest.mark.slow
@pytest.mark.parametrize("step", _all_steps(), ids=lambda s: s.id)
def test_guide_block_runs(step, tmp_path_factory, built_fmus):
    page_steps = steps(step.page)
    index = next(i for i, s in enumerate(page_steps) if s.block.line == step.block.line)
    if step.page not in _done:
        _done[step.page] = (_workspace(tmp_path_factory.mktemp(step.page.stem)), 0)
    work, ran = _done[step.page]
    for earlier in page_steps[ran:index + 1]:
        _done[step.page] = (work, page_steps.index(earlier) + 1)
        if earlier.skip is not None:
            continue
        proc = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", earlier.command], cwd=work,
                              env=_env(), capture_output=True, text=True, timeout=TIMEOUT)
        if proc.returncode != 0:
            pytest.fail(f"{earlier.id} exited {proc.returncode} in {work}:\n{earlier.command}\n"
                        f"--- stdout\n{proc.stdout[-3000:]}\n--- stderr\n{proc.stderr[-3000:]}")
    if step.skip is not None:
        pytest.skip(f"{step.id}: {step.skip}")
