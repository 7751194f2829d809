"""Build the component FMUs with pythonfmu.

Each FMU script is a ``*_fmu.py`` file beside its model (``components/<concern>/``) whose
module name is unique across the project (pythonfmu imports the script by its file name, and
two FMUs whose scripts share a name collide in ``sys.modules``). The script's
:class:`~components.fmi.adapter.ComponentSlave` subclass gives the FMU its model identifier.

Code isolation: an FMU runs its own build's code whatever else the host process has imported.
Every pythonfmu FMU puts its resources first on ``sys.path`` and imports from there, and a
process has one ``sys.modules``: a top-level package named ``components`` would be shared by
every FMU in the process (the first one loaded would supply the code for all) and would clash
with any host module of that name. So each FMU bundles the package under a name derived from
its sources' hash, ``wave_preview_<hash>`` (:func:`bundle_name`), with the package's absolute
imports rewritten to it, and its entry module (the script, rewritten the same way) is
``<script>_<hash>``. FMUs of different sources never share code.

What an FMU carries, and when it is rebuilt: each FMU bundles only the package modules its
script imports, directly or through other modules (:func:`bundled_files`: the import
statements found by reading the sources, each package's ``__init__.py`` on the way, and the
package data files, ``.csv``/``.txt``/``.json``, whose path relative to the package one of
those modules names, e.g. ``"data/buoy_spectra.csv"``). Its :func:`source_hash` is the hash of
those files, its script and this build recipe, so an FMU is rebuilt exactly when the code it
contains changed: adding a controller under ``components/control/`` builds that FMU alone
(unless the new code is also imported by the others, e.g. from ``control/__init__.py``), and
editing ``components/reference/square.py`` rebuilds the Reference FMU alone. Module-level
imports and those inside functions are both followed; a module imported by a computed name
(``importlib.import_module(name)``) is not, and the build refuses no such module: keep
imports static.

Each FMU also carries a ``requirements.txt`` with its third-party packages as loose as the
project's own dependencies (``pythonfmu deploy`` installs them) and a ``source_hash.txt``
recording its source hash: :func:`ensure_built` rebuilds an FMU whose sources changed.
Archives are deflated.
"""
from __future__ import annotations

import ast
import hashlib
import os
import re
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import components
# Imported here, before this process loads any FMU: a loaded pythonfmu FMU puts its resources
# first on sys.path, and a pythonfmu first imported after that is the FMU's bundled copy,
# which has no binaries to build with.
from pythonfmu.builder import FmuBuilder

PACKAGE_DIR = Path(components.__file__).resolve().parent
REQUIREMENTS = ("numpy", "scipy", "casadi", "daqp")
DISTRIBUTION = "wave-preview-nmpc"
PACKAGE = "components"
# Package data an FMU carries when one of its modules names the file (bundled_files).
DATA_SUFFIXES = (".csv", ".txt", ".json")
# The model options every FMU declares; canHandleVariableCommunicationStepSize comes from the
# slave class (ComponentSlave.FIXED_STEP).
MODEL_OPTIONS = dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True, needsExecutionTool=True)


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


def discover(package_dir: Optional[Path] = None) -> Dict[str, FmuSource]:
    """All FMU scripts in the package (or another copy of it, ``package_dir``), by model
    identifier (found without importing them)."""
    found: Dict[str, FmuSource] = {}
    for script in sorted(Path(package_dir or PACKAGE_DIR).rglob("*_fmu.py")):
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


def _module_file(parts: Sequence[str], package_dir: Path) -> Optional[Path]:
    """The file of the package's module ``components.<parts>`` (``()``: the package), or None."""
    base = package_dir.joinpath(*parts)
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if parts and base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


_IMPORTS: Dict[Tuple[str, int, int], list] = {}   # (path, mtime, size) -> its import statements


def _import_statements(path: Path) -> list:
    """The import statements of a source file, at any depth of its statements (also those
    inside functions), parsed once per file version."""
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key not in _IMPORTS:
        found, todo = [], list(ast.parse(path.read_text(), filename=str(path)).body)
        while todo:
            node = todo.pop()
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                found.append(node)
                continue
            for name in ("body", "orelse", "finalbody", "handlers", "cases"):
                todo.extend(n for n in getattr(node, name, ()) if isinstance(n, (ast.stmt, ast.excepthandler,
                                                                                  getattr(ast, "match_case", ()))))
        _IMPORTS[key] = found
    return _IMPORTS[key]


def _imported_modules(path: Path, module: Optional[Tuple[str, ...]]):
    """The package modules (as name parts after ``components``) that the source at ``path``
    imports; ``module`` is its own name parts (None for a script outside the package, whose
    imports are absolute). ``from X import y`` yields X and, when it is one, the submodule X.y."""
    for node in _import_statements(path):
        if isinstance(node, ast.Import):
            for alias in node.names:
                top, *rest = alias.name.split(".")
                if top == PACKAGE:
                    yield tuple(rest), ()
        elif node.level == 0:
            top, *rest = (node.module or "").split(".")
            if top == PACKAGE:
                yield tuple(rest), tuple(a.name for a in node.names)
        elif module is not None:
            package = module if path.name == "__init__.py" else module[:-1]
            if node.level - 1 > len(package):
                raise ValueError(f"{path}: relative import beyond the package, line {node.lineno}")
            base = package[:len(package) - (node.level - 1)] + (tuple(node.module.split(".")) if node.module else ())
            yield base, tuple(a.name for a in node.names)


def bundled_files(source: "FmuSource", package_dir: Optional[Path] = None) -> List[Path]:
    """The package files the FMU of ``source`` carries (module docstring, "What an FMU
    carries"), sorted."""
    package_dir = Path(package_dir or PACKAGE_DIR)
    found: Dict[Path, Optional[Tuple[str, ...]]] = {}
    todo: List[Tuple[Path, Optional[Tuple[str, ...]]]] = [(Path(source.script), None)]

    files: Dict[Tuple[str, ...], Optional[Path]] = {}

    def module_file(parts: Tuple[str, ...]) -> Optional[Path]:
        if parts not in files:
            files[parts] = _module_file(parts, package_dir)
        return files[parts]

    def add(parts: Tuple[str, ...]) -> bool:
        if module_file(parts) is None:
            return False
        for i in range(len(parts) + 1):           # importing a.b.c runs a/__init__, a/b/__init__
            g = module_file(parts[:i])
            if g is not None and g not in found:
                found[g] = parts[:i]
                todo.append((g, parts[:i]))
        return True

    while todo:
        path, module = todo.pop()
        for base, names in _imported_modules(path, module):
            if not add(base):
                raise ValueError(f"{path}: imports {'.'.join((PACKAGE,) + base)}, which is not a module of "
                                 f"{package_dir}")
            for name in names:
                add(base + (name,))
    texts = "\n".join(f.read_text() for f in list(found) + [Path(source.script)])
    for f in _data_files(package_dir):
        if f.relative_to(package_dir).as_posix() in texts:
            found[f] = None
    return sorted(found)


def _data_files(package_dir: Path) -> Iterable[Path]:
    for f in sorted(package_dir.rglob("*")):
        if f.is_file() and f.suffix in DATA_SUFFIXES and "__pycache__" not in f.parts:
            yield f


def source_hash(source: "FmuSource", package_dir: Optional[Path] = None) -> str:
    """Hash of what the FMU of ``source`` is built from: its bundled files
    (:func:`bundled_files`), its script and this build module."""
    package_dir = Path(package_dir or PACKAGE_DIR)
    return _digest([f.relative_to(package_dir).as_posix() for f in bundled_files(source, package_dir)],
                   Path(source.script), package_dir)


def _digest(files: Iterable[str], script: Path, package_dir: Path) -> str:
    """SHA-256 of the package files ``files`` (paths relative to the package), the script and
    this build module; raises FileNotFoundError when one of the files is gone."""
    h = hashlib.sha256()
    for rel in sorted(files):
        h.update(rel.encode() + b"\0")
        h.update((package_dir / rel).read_bytes())
    h.update(b"script\0" + script.read_bytes())
    h.update(b"build\0" + Path(__file__).read_bytes())
    h.update(b"binary\0" + URI_FIX_SOURCE.read_bytes())
    return h.hexdigest()


def requirements_text() -> str:
    """The FMU's third-party requirements, as the project's own dependencies state them
    (``numpy>=1.24``), not the versions this machine happens to have."""
    try:
        declared = metadata.requires(DISTRIBUTION) or []
    except metadata.PackageNotFoundError:
        declared = []
    lines = []
    for pkg in REQUIREMENTS:
        spec = next((r.split(";")[0].strip() for r in declared
                     if re.match(rf"{re.escape(pkg)}\b(?![-_.\w])", r) and "extra ==" not in r), pkg)
        lines.append(spec)
    return "\n".join(lines) + "\n"


def bundle_name(digest: str) -> str:
    """The top-level name the package is bundled under in an FMU of source hash ``digest``."""
    return f"wave_preview_{digest[:16]}"


_IMPORT = re.compile(r"^(\s*)(from|import)\s+components(?=[\s.])", re.M)


def rewrite_imports(source: str, package: str) -> str:
    """``source`` with its absolute imports of ``components`` redirected to ``package``."""
    def repl(m):
        indent, keyword = m.group(1), m.group(2)
        line_end = source.find("\n", m.end())
        rest = source[m.end():line_end if line_end >= 0 else len(source)]
        if keyword == "import":
            if rest.strip():   # ``import components.x``: later ``components.x`` references would break
                raise ValueError(f"write 'from components... import ...' instead of 'import components{rest}'")
            return f"{indent}import {package} as components"
        return f"{indent}{keyword} {package}"
    out = _IMPORT.sub(repl, source)
    left = [n for n in ast.walk(ast.parse(out))
            if isinstance(n, ast.ImportFrom) and n.level == 0 and (n.module or "").split(".")[0] == "components"
            or isinstance(n, ast.Import) and any(a.name.split(".")[0] == "components" for a in n.names)]
    if left:
        raise ValueError(f"an import of components the build cannot redirect, line {left[0].lineno}")
    return out


def _bundle_package(dest: Path, package: str, files: Iterable[Path]) -> Path:
    """Copy ``files`` (of the package) to ``dest/package`` with their imports rewritten."""
    pkg = dest / package
    pkg.mkdir()
    for f in files:
        target = pkg / f.relative_to(PACKAGE_DIR)
        target.parent.mkdir(parents=True, exist_ok=True)
        if f.suffix == ".py":
            target.write_text(rewrite_imports(f.read_text(), package))
        else:
            shutil.copyfile(f, target)
    return pkg


def _builder_has_binaries() -> bool:
    """Whether the ``pythonfmu`` this process builds with carries the native wrapper (an FMU's
    bundled copy does not)."""
    import sys
    root = Path(sys.modules[FmuBuilder.__module__].__file__).resolve().parent
    return any(p.suffix in (".so", ".dll", ".dylib") for p in (root / "resources" / "binaries").rglob("*"))


def _build_in_fresh_process(name: str, dest: Path) -> Path:
    """``python -m fmus build NAME --force --out DEST`` in a new process, whose ``pythonfmu``
    is the installed one."""
    import subprocess
    import sys
    root = PACKAGE_DIR.parent
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), *filter(None, [os.environ.get("PYTHONPATH")])]))
    proc = subprocess.run([sys.executable, "-m", "fmus", "build", name, "--force", "--out", str(dest)],
                          cwd=root, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"building {name}.fmu in a fresh process failed (exit {proc.returncode}): "
                           f"{(proc.stderr or proc.stdout).strip()[-2000:]}")
    return dest / f"{name}.fmu"


def build(name: str, dest: Optional[Path] = None, sources: Optional[Dict[str, FmuSource]] = None) -> Path:
    """Build one FMU into ``dest`` (default :func:`default_fmu_dir`) and return its path.

    In a process that loaded a pythonfmu FMU before this module (its bundled ``pythonfmu``,
    without binaries, is then the one imported), a project FMU is built in a fresh process."""
    known = discover()
    sources = sources or known
    if name not in sources:
        raise ValueError(f"unknown FMU {name!r}; known: {sorted(sources)}")
    dest = Path(dest or default_fmu_dir())
    dest.mkdir(parents=True, exist_ok=True)
    if not _builder_has_binaries() and sources.get(name) == known.get(name):
        return _build_in_fresh_process(name, dest)
    src = sources[name]
    digest = source_hash(src)
    package = bundle_name(digest)
    script_text = src.script.read_text()
    entry_module = f"{src.script.stem}_{digest[:12]}"
    with tempfile.TemporaryDirectory(prefix="wave_nmpc_fmu_") as tmp:
        tmp = Path(tmp)
        stage = tmp / "src"
        stage.mkdir()
        pkg = _bundle_package(stage, package, bundled_files(src))
        entry = stage / f"{entry_module}.py"
        entry.write_text(rewrite_imports(script_text, package))
        (stage / "requirements.txt").write_text(requirements_text())
        (stage / "source_hash.txt").write_text(digest)
        try:
            slave = _slave_class(entry, src.name)
            staged = FmuBuilder.build_FMU(
                entry, dest=tmp / f"{name}.fmu",
                project_files=[pkg, stage / "requirements.txt", stage / "source_hash.txt"],
                **MODEL_OPTIONS,
            )
        finally:
            # The staged copies were imported from folders about to be deleted.
            _forget_modules(package, entry_module)
        _check_binaries(Path(staged))
        _check_step_flag(Path(staged), slave)
        # Built aside and moved in one step: a reader of fmus/ (another run, a study worker)
        # never sees a half-written zip.
        out = dest / f"{name}.fmu"
        part = dest / f".{name}.fmu.{os.getpid()}.part"
        try:
            _deflate(Path(staged), part, _binary_replacements(name))
            os.replace(part, out)
        finally:
            part.unlink(missing_ok=True)
    return out


def _slave_class(entry: Path, name: str):
    """The slave class of a staged entry module (imported as pythonfmu's builder will)."""
    import importlib.util
    import sys
    sys.path.insert(0, str(entry.parent))
    try:
        spec = importlib.util.spec_from_file_location(entry.stem, entry)
        module = importlib.util.module_from_spec(spec)
        sys.modules[entry.stem] = module
        spec.loader.exec_module(module)
        return getattr(module, name)
    finally:
        sys.path.remove(str(entry.parent))


def _forget_modules(*names: str) -> None:
    import sys
    for mod in [m for m in sys.modules if m.split(".")[0] in names]:
        del sys.modules[mod]


def _check_step_flag(path: Path, slave) -> None:
    import xml.etree.ElementTree as ET
    with zipfile.ZipFile(path) as z:
        cs = ET.fromstring(z.read("modelDescription.xml")).find("CoSimulation")
    declared = cs.get("canHandleVariableCommunicationStepSize")
    expected = "false" if getattr(slave, "FIXED_STEP", None) else "true"
    if declared != expected:
        raise RuntimeError(f"{path.name}: canHandleVariableCommunicationStepSize={declared}, expected {expected}")


def _deflate(src: Path, dest: Path, replace: Optional[Dict[str, tuple]] = None) -> None:
    """A deflated copy of the (stored) archive pythonfmu writes; ``replace`` maps an entry to
    (the name its bytes move to, the bytes that take its place)."""
    replace = replace or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            entries = [(info.filename, data)]
            if info.filename in replace:
                moved_to, instead = replace[info.filename]
                entries = [(moved_to, data), (info.filename, instead)]
            for filename, payload in entries:
                out = zipfile.ZipInfo(filename, info.date_time)
                out.external_attr = info.external_attr
                zout.writestr(out, payload, compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)


# pythonfmu 0.7.0's wrapper reads a percent-encoded resource URI (a non-ASCII path) wrong and
# crashes in fmi2Instantiate in every host; each FMU's binary for this platform is therefore
# resource_uri.c, which decodes the URI and passes every call through to the wrapper shipped
# beside it under WRAPPER (docs/fmi/index.md). Part of every FMU's source hash.
URI_FIX_SOURCE = Path(__file__).with_name("resource_uri.c")
WRAPPER = "libpythonfmu-export.so"
_URI_FIX: Dict[str, Optional[bytes]] = {}


def uri_fix_binary() -> Optional[bytes]:
    """resource_uri.c compiled for this machine (once per process); None, with a warning,
    without a working C compiler (the FMUs then keep pythonfmu's wrapper alone)."""
    if "binary" in _URI_FIX:
        return _URI_FIX["binary"]
    import subprocess
    import warnings

    from ..control.codegen import CodegenError, compiler
    binary, why = None, ""
    try:
        cc = compiler()
    except CodegenError as exc:
        cc, why = None, str(exc)
    if cc is None:
        why = why or "no C compiler found (set CC, or install gcc)"
    else:
        with tempfile.TemporaryDirectory(prefix="wave_nmpc_urifix_") as tmp:
            lib = Path(tmp) / "fix.so"
            cmd = [*cc, "-O2", "-fPIC", "-shared", str(URI_FIX_SOURCE), "-o", str(lib), "-ldl"]
            try:
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
                if proc.returncode == 0 and lib.is_file():
                    binary = lib.read_bytes()
                else:
                    why = f"{' '.join(cmd)} failed: {(proc.stderr or proc.stdout).strip()[-300:]}"
            except (OSError, subprocess.TimeoutExpired) as exc:
                why = f"{' '.join(cmd)} failed: {exc}"
    if binary is None:
        warnings.warn(f"the FMUs are built without the resource-URI fix ({why}): they crash when started "
                      f"from a path that is not plain ASCII", RuntimeWarning, stacklevel=2)
    _URI_FIX["binary"] = binary
    return binary


def _binary_replacements(name: str) -> Dict[str, tuple]:
    """The entries :func:`_deflate` replaces: this platform's binary, on Linux."""
    import sys
    if not sys.platform.startswith("linux"):
        return {}
    binary = uri_fix_binary()
    if binary is None:
        return {}
    return {f"binaries/linux64/{name}.so": (f"binaries/linux64/{WRAPPER}", binary)}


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


def is_current(path: Path, source: Optional[FmuSource] = None) -> bool:
    """True when the FMU at ``path`` exists and was built from the current sources of
    ``source`` (default: the FMU of this package the file is named after).

    The files an FMU carries are a function of their own contents (their imports), so it is
    current when the hash of the current versions of the files it carries, its script and
    this module equals the hash it recorded: no import needs to be read again (fast enough
    for every run's start)."""
    path = Path(path)
    if not path.exists():
        return False
    if source is None:
        source = discover().get(path.stem)
        if source is None:
            return False
    try:
        with zipfile.ZipFile(path) as z:
            built = z.read("resources/source_hash.txt").decode().strip()
            prefix = f"resources/{bundle_name(built)}/"
            files = [n[len(prefix):] for n in z.namelist() if n.startswith(prefix) and not n.endswith("/")]
    except (OSError, KeyError, zipfile.BadZipFile):
        return False
    try:
        return _digest(files, Path(source.script), PACKAGE_DIR) == built
    except OSError:     # a file it carries is gone from the package
        return False


def ensure_built(names: Optional[Iterable[str]] = None, dest: Optional[Path] = None,
                 log=print) -> Dict[str, Path]:
    """Build the named FMUs (default: all) that are missing or stale, each judged by its own
    sources (:func:`source_hash`); return name -> path."""
    sources = discover()
    names = list(names) if names is not None else sorted(sources)
    dest = Path(dest or default_fmu_dir())
    paths = {}
    for name in names:
        path = dest / f"{name}.fmu"
        if not is_current(path, sources[name]):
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
    # ``check`` is the checker's (the fmucheck package, which knows nothing of the build):
    # fmus/__main__.py hands it over before this parser sees it.
    sub.add_parser("check", help="check FMUs in child processes (python -m fmus check -h)", add_help=False)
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
