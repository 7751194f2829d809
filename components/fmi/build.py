"""Build the component FMUs with pythonfmu.

Each FMU script is a ``*_fmu.py`` file beside its model (``components/<concern>/``) whose
module name is unique across the project (pythonfmu imports the script by its file name, and
two FMUs whose scripts share a name collide in ``sys.modules``). The script's
:class:`~components.fmi.adapter.ComponentSlave` subclass gives the FMU its model identifier.

Each FMU bundles the whole ``components`` package (so it runs where this project is not
installed) and a ``requirements.txt`` with its third-party packages (``pythonfmu deploy``
installs them). A ``source_hash.txt`` in its resources records the sources it was built from:
:func:`ensure_built` rebuilds an FMU whose sources changed.
"""
from __future__ import annotations

import ast
import hashlib
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Dict, Iterable, List, Optional

import components
# Imported here, before this process loads any FMU: a loaded pythonfmu FMU puts its resources
# first on sys.path, and a pythonfmu first imported after that is the FMU's bundled copy,
# which has no binaries to build with.
from pythonfmu.builder import FmuBuilder

PACKAGE_DIR = Path(components.__file__).resolve().parent
REQUIREMENTS = ("numpy", "scipy", "casadi")


@dataclass(frozen=True)
class FmuSource:
    """One FMU: its model identifier (the slave class name) and its script."""

    name: str
    script: Path


def default_fmu_dir() -> Path:
    """``fmus/`` of the source checkout when run from one, else ``./fmus``.

    ``WAVE_NMPC_FMU_DIR`` overrides both."""
    env = os.environ.get("WAVE_NMPC_FMU_DIR")
    if env:
        return Path(env)
    checkout = PACKAGE_DIR.parent
    if (checkout / "pyproject.toml").exists() and (checkout / "fmus").is_dir():
        return checkout / "fmus"
    return Path.cwd() / "fmus"


def discover() -> Dict[str, FmuSource]:
    """All FMU scripts in the package, by model identifier (found without importing them)."""
    found: Dict[str, FmuSource] = {}
    for script in sorted(PACKAGE_DIR.rglob("*_fmu.py")):
        tree = ast.parse(script.read_text())
        for node in tree.body:
            if isinstance(node, ast.ClassDef) and any(
                    getattr(b, "id", getattr(b, "attr", None)) == "ComponentSlave" for b in node.bases):
                if node.name in found:
                    raise ValueError(f"FMU name {node.name} defined twice: {found[node.name].script} and {script}")
                found[node.name] = FmuSource(node.name, script)
    stems = [s.script.stem for s in found.values()]
    dupes = {s for s in stems if stems.count(s) > 1}
    if dupes:
        raise ValueError(f"FMU scripts must have unique file names, duplicated: {sorted(dupes)}")
    return found


def source_hash() -> str:
    """Hash of every file bundled into the FMUs (the components package)."""
    h = hashlib.sha256()
    for f in sorted(_bundled_files()):
        h.update(str(f.relative_to(PACKAGE_DIR)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _bundled_files() -> Iterable[Path]:
    for f in PACKAGE_DIR.rglob("*"):
        if f.is_file() and "__pycache__" not in f.parts and f.suffix in (".py", ".csv", ".txt", ".json"):
            yield f


def requirements_text() -> str:
    lines = []
    for pkg in REQUIREMENTS:
        try:
            lines.append(f"{pkg}>={metadata.version(pkg)}")
        except metadata.PackageNotFoundError:
            lines.append(pkg)
    return "\n".join(lines) + "\n"


def build(name: str, dest: Optional[Path] = None, sources: Optional[Dict[str, FmuSource]] = None) -> Path:
    """Build one FMU into ``dest`` (default :func:`default_fmu_dir`) and return its path."""
    sources = sources or discover()
    if name not in sources:
        raise ValueError(f"unknown FMU {name!r}; known: {sorted(sources)}")
    dest = Path(dest or default_fmu_dir())
    dest.mkdir(parents=True, exist_ok=True)
    src = sources[name]
    with tempfile.TemporaryDirectory(prefix="wave_nmpc_fmu_") as tmp:
        tmp = Path(tmp)
        pkg = tmp / "components"
        shutil.copytree(PACKAGE_DIR, pkg, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        (tmp / "requirements.txt").write_text(requirements_text())
        (tmp / "source_hash.txt").write_text(source_hash())
        staged = FmuBuilder.build_FMU(
            src.script, dest=tmp / f"{name}.fmu",
            project_files=[pkg, tmp / "requirements.txt", tmp / "source_hash.txt"],
            canGetAndSetFMUstate=True, canSerializeFMUstate=True,
            canHandleVariableCommunicationStepSize=True, needsExecutionTool=True,
        )
        _check_binaries(Path(staged))
        # Built aside and moved in one step: a reader of fmus/ (another run, a study worker)
        # never sees a half-written zip.
        out = dest / f"{name}.fmu"
        part = dest / f".{name}.fmu.{os.getpid()}.part"
        shutil.copy2(staged, part)
        os.replace(part, out)
    return out


def _check_binaries(path: Path) -> None:
    """A pythonfmu FMU without its binaries loads nowhere. That happens when the ``pythonfmu``
    imported here is the copy bundled in an FMU loaded earlier in this process (an FMU puts
    its resources first on ``sys.path``): refuse to leave such an FMU behind."""
    with zipfile.ZipFile(path) as z:
        if not any(n.startswith("binaries/") and n.endswith((".so", ".dll", ".dylib")) for n in z.namelist()):
            path.unlink()
            import pythonfmu
            raise RuntimeError(f"built {path.name} without binaries: the pythonfmu in use "
                               f"({pythonfmu.__file__}) has none; build in a fresh process")


def is_current(path: Path, digest: Optional[str] = None) -> bool:
    """True when the FMU at ``path`` exists and was built from the current sources."""
    if not path.exists():
        return False
    try:
        with zipfile.ZipFile(path) as z:
            built = z.read("resources/source_hash.txt").decode().strip()
    except (KeyError, zipfile.BadZipFile):
        return False
    return built == (digest or source_hash())


def ensure_built(names: Optional[Iterable[str]] = None, dest: Optional[Path] = None,
                 log=print) -> Dict[str, Path]:
    """Build the named FMUs (default: all) that are missing or stale; return name -> path."""
    sources = discover()
    names = list(names) if names is not None else sorted(sources)
    dest = Path(dest or default_fmu_dir())
    digest = source_hash()
    paths = {}
    for name in names:
        path = dest / f"{name}.fmu"
        if not is_current(path, digest):
            if log:
                log(f"building {path}")
            build(name, dest, sources)
        paths[name] = path
    return paths


def main(argv: Optional[List[str]] = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m fmus", description="Build the component FMUs.")
    sub = parser.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help="build FMUs (all by default)")
    b.add_argument("names", nargs="*", help="FMU names (default: all)")
    b.add_argument("--out", type=Path, default=None, help="destination folder (default: fmus/)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    sub.add_parser("list", help="list the FMUs that can be built")
    sub.add_parser("check", help="check FMUs in child processes (python -m fmus check -h)", add_help=False)
    import sys
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["check"]:
        from components.fmi.checker import main as check_main
        return check_main(argv[1:])
    args = parser.parse_args(argv)
    if args.cmd == "list":
        for name, src in discover().items():
            print(f"{name:12s} {src.script.relative_to(PACKAGE_DIR.parent)}")
        return 0
    names = args.names or sorted(discover())
    if args.force:
        for n in names:
            print(f"building {build(n, args.out)}")
    else:
        ensure_built(names, args.out)
    return 0
