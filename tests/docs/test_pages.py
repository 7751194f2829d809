"""The pages cannot point at what is not there: every relative link and image of every
Markdown page (README, CHANGELOG, docs/) names an existing file and, with ``#anchor``, an
existing heading; every repository path a page names in code exists; every docs page is in
the site's nav; no committed file names a path of one particular machine."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest
import yaml

from .pages import DOCS, ROOT, anchors, links, pages, read, repository_paths

PAGES = pages()


def _ids(paths):
    return [str(p.relative_to(ROOT)) for p in paths]


def test_the_pages_are_found():
    names = set(_ids(PAGES))
    assert {"README.md", "CHANGELOG.md", "docs/index.md", "docs/architecture.md"} <= names


@pytest.mark.parametrize("path", PAGES, ids=_ids(PAGES))
def test_every_relative_link_names_an_existing_file_and_anchor(path):
    page = read(path)
    broken = []
    for target, line in links(page):
        url = urlparse(target)
        if url.scheme or target.startswith("//"):
            continue                                    # http(s), mailto: not checked offline
        file = (path.parent / unquote(url.path)).resolve() if url.path else path
        if not file.exists():
            broken.append(f"{page.name}:{line}: {target} (no file {file.relative_to(ROOT) if file.is_relative_to(ROOT) else file})")
            continue
        if not file.is_relative_to(ROOT):
            broken.append(f"{page.name}:{line}: {target} leaves the repository")
            continue
        if url.fragment and file.suffix == ".md" and url.fragment not in anchors(read(file)):
            broken.append(f"{page.name}:{line}: {target} (no heading #{url.fragment} in {file.relative_to(ROOT)})")
    assert not broken, "\n".join(broken)


@pytest.mark.parametrize("path", PAGES, ids=_ids(PAGES))
def test_every_repository_path_a_page_names_exists(path):
    page = read(path)
    missing = [f"{page.name}:{line}: `{p}`" for p, line in repository_paths(page)
               if not (ROOT / p).exists() and not _build_output(p)]
    assert not missing, "these files or folders are not in the repository:\n" + "\n".join(missing)


def _build_output(path: str) -> bool:
    """FMUs and the site are built, not committed."""
    return path.startswith("fmus/") and (path.endswith(".fmu") or path.rstrip("/") == "fmus")


def _nav_pages(node):
    if isinstance(node, str):
        yield node
    elif isinstance(node, list):
        for item in node:
            yield from _nav_pages(item)
    elif isinstance(node, dict):
        for value in node.values():
            yield from _nav_pages(value)


def test_every_docs_page_is_in_the_site_nav_and_every_nav_entry_is_a_page():
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    nav = [p for p in _nav_pages(config["nav"]) if not urlparse(p).scheme]
    on_disk = sorted(str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md"))
    assert sorted(set(on_disk) - set(nav)) == [], "add these pages to mkdocs.yml's nav"
    assert sorted(set(nav) - set(on_disk)) == [], "mkdocs.yml's nav names pages that do not exist"


# A home or work folder of one machine: a user's folder under home or Users, root's home, the
# work folder, a Windows user's folder.
_MACHINE_PATH = re.compile(r"(?<![\w.~/-])(?:/(?:home|Users)/[\w.-]+/|/(?:root|work)/|[A-Za-z]:\\\\?Users\\)")


def _tracked_files():
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the committed files are unknown")
    return [ROOT / f for f in out.decode().split("\0") if f]


def test_no_committed_file_names_a_path_of_one_machine():
    found = []
    for path in _tracked_files():
        if not path.is_file():
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue                                    # images, archives
        for n, line in enumerate(text.splitlines(), 1):
            if _MACHINE_PATH.search(line):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:120]}")
    assert not found, "\n".join(found)


def test_the_machine_path_pattern_finds_what_it_should():
    # Against hand-picked lines: both ways, so the pattern above cannot quietly match nothing.
    # (assembled, so that this file does not hold such a path itself)
    assert _MACHINE_PATH.search("see /" + "home/kyle/data/spectra.csv")
    assert _MACHINE_PATH.search("(`/" + "work/shared/seed/paper.txt`)")
    assert _MACHINE_PATH.search("C:" + "\\Users\\me\\fmus")
    assert not _MACHINE_PATH.search("python -m tests.hosts.wiring scenarios/cpd_W1.toml /tmp/cpd")
    assert not _MACHINE_PATH.search("~/.cache/wave-preview-nmpc/fmus")
    assert not _MACHINE_PATH.search("components/work/x.py")
