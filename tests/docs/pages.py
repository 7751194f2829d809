"""Reading the project's Markdown pages: which pages there are, their links, headings, code
blocks and the repository paths they name (shared by the page tests and the guide harness)."""
from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterator, List, Tuple

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
_SKIP_DIRS = {".git", ".venv", "site", "results", "build", "node_modules", "__pycache__", ".pytest_cache"}

_FENCE = re.compile(r"^(?P<indent> {0,3})(?P<fence>`{3,}|~{3,})(?P<info>[^`\n]*)$")
_INLINE_CODE = re.compile(r"(`+)(.+?)\1", re.S)
_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?(?P<target>[^)\s>]*)>?(?:\s+\"[^\"]*\")?\s*\)")
_REF_DEF = re.compile(r"^ {0,3}\[[^\]]+\]:\s*<?(?P<target>\S+?)>?(?:\s|$)", re.M)
_HEADING = re.compile(r"^(#{1,6})\s+(?P<text>.*?)\s*#*\s*$")
_ATTR_ID = re.compile(r"\{[^}]*#(?P<id>[\w-]+)[^}]*\}\s*$")
_HTML_ID = re.compile(r"<[^>]+\bid=\"(?P<id>[^\"]+)\"")


def pages() -> List[Path]:
    """Every Markdown file of the repository (README, CHANGELOG, docs/, examples/, ...)."""
    out = []
    for path in sorted(ROOT.rglob("*.md")):
        if not _SKIP_DIRS & set(path.relative_to(ROOT).parts):
            out.append(path)
    return out


@dataclass
class CodeBlock:
    language: str
    text: str
    line: int                      # of the opening fence, 1-based
    markers: List[str] = field(default_factory=list)   # the `<!-- guide: ... -->` comments before it


@dataclass
class Page:
    path: Path
    prose: str                     # the page without its fenced blocks (one blank line each)
    blocks: List[CodeBlock]

    @property
    def name(self) -> str:
        return str(self.path.relative_to(ROOT))


_MARKER = re.compile(r"^\s*<!--\s*guide:\s*(?P<body>.*?)\s*-->\s*$")


def read(path: Path) -> Page:
    lines = path.read_text(encoding="utf-8").splitlines()
    prose: List[str] = []
    blocks: List[CodeBlock] = []
    markers: List[str] = []
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if m is None:
            marker = _MARKER.match(lines[i])
            if marker:
                markers.append(marker.group("body"))
            elif lines[i].strip():
                markers = []
            prose.append(lines[i])
            i += 1
            continue
        fence, start = m.group("fence"), i
        body: List[str] = []
        i += 1
        while i < len(lines) and not (lines[i].strip().startswith(fence[0] * len(fence))
                                      and set(lines[i].strip()) == {fence[0]}):
            body.append(lines[i])
            i += 1
        i += 1   # the closing fence
        language = (m.group("info").strip().split() or [""])[0].strip("{}.").lower()
        blocks.append(CodeBlock(language, "\n".join(body) + "\n", start + 1, markers))
        markers = []
        prose.append("")
    return Page(path, "\n".join(prose), blocks)


def links(page: Page) -> Iterator[Tuple[str, int]]:
    """(target, line) of every inline link, image and link definition outside code."""
    text = _INLINE_CODE.sub(lambda m: " " * len(m.group(0)), page.prose)
    for rx in (_LINK, _REF_DEF):
        for m in rx.finditer(text):
            yield m.group("target"), text.count("\n", 0, m.start()) + 1


def slugify(text: str) -> str:
    """A heading's anchor as Python-Markdown's toc (and so MkDocs) makes it."""
    text = _LINK.sub(lambda m: m.group(0)[1:m.group(0).index("](")], text)
    text = re.sub(r"<[^>]+>", "", text).replace("`", "").replace("*", "")
    text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    text = re.sub(r"[^\w\s-]", "", text).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


def anchors(page: Page) -> Dict[str, int]:
    """Every anchor a link may name on the page: heading slugs (a repeated one gets ``_1``,
    ``_2``, as in toc), ``{#id}`` attributes and HTML ``id``s."""
    found: Dict[str, int] = {}
    for n, line in enumerate(page.prose.splitlines(), 1):
        h = _HEADING.match(line)
        if h:
            text = h.group("text")
            attr = _ATTR_ID.search(text)
            if attr:
                found[attr.group("id")] = n
                continue
            slug = slugify(text)
            unique, k = slug, 0
            while unique in found:
                k += 1
                unique = f"{slug}_{k}"
            found[unique] = n
        for m in _HTML_ID.finditer(line):
            found[m.group("id")] = n
    return found


# A repository path in inline code: a top-level folder of the repository, then a path (no
# placeholders, globs or options).
_REPO_PATH = re.compile(r"^(?:components|orchestrator|fmus|scenarios|tests|benchmarks|docs|examples)/[\w./-]*$")


def repository_paths(page: Page) -> Iterator[Tuple[str, int]]:
    """(path, line) of every inline-code span in the prose that names a file or folder of the
    repository (``orchestrator/scenario.py``, ``components/control/``)."""
    for m in _INLINE_CODE.finditer(page.prose):
        span = m.group(2).strip()
        if _REPO_PATH.match(span) and ".." not in span:
            yield span, page.prose.count("\n", 0, m.start()) + 1
