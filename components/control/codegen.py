"""CasADi functions compiled to C, kept in a disk cache (the NMPC's fast path).

CasADi evaluates its expression graphs in a virtual machine; the same graph generated as C
and compiled runs several times faster (the NMPC's Hessian and Jacobian evaluations, most
of an IPOPT solve, by about 4x). Compiling takes a few seconds, so each library is built
once and kept:

* the key is the SHA-256 of the generated C source, the compiler command and flags, the
  CasADi version and the machine architecture: a changed model, weight or horizon generates
  other source and so another library, and a cached library can never be stale;
* the cache folder is ``$WAVE_PREVIEW_NMPC_CACHE`` if set, else
  ``$XDG_CACHE_HOME/wave-preview-nmpc``, else ``~/.cache/wave-preview-nmpc``;
* the compiler is ``$CC`` if set, else ``gcc``, else ``cc``, with ``-O2`` (measured on the
  NMPC's N = 20 problem: 3 s of compilation, and -O3 runs no faster);
* the folder is created private to the user (mode 0700); an existing folder that is not the
  user's own, that group or others can write, or that sits in a folder others could write
  without the sticky bit is refused (whoever can write or replace it could put code into
  every NMPC process, :mod:`components.private_folders`): the cache then falls back, with a
  warning, to the private folder ``<tempdir>/wave-preview-nmpc-<uid>`` (refused in turn if it
  is not private);
* each library ``<name>_<key>.so`` is stored with a record ``<name>_<key>.json`` of its
  full key and SHA-256, and verified against both before it is returned: a truncated,
  foreign (another configuration's) or modified library is rebuilt with a warning
  (``RuntimeWarning``), never loaded;
* a library is compiled into a private temporary folder in the cache folder and renamed into
  place, under an exclusive lock (``<name>_<key>.lock``, ``fcntl.flock``) held while it is
  verified or built, so processes sharing the cache (a study's worker pool) never see a
  partial file and build each library once;
* nothing is ever removed but an unloadable library: the folder may be deleted at any time
  (libraries are 0.2-0.6 MB each; a compile killed midway can leave a ``.name_*`` folder).

Every failure (no compiler, a compiler error, an unwritable cache) raises
:class:`CodegenError` saying what failed; the caller decides on the fallback.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import platform
import shlex
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path
from typing import Iterable, Optional, Sequence

from .. import private_folders

try:
    import fcntl
except ImportError:       # pragma: no cover - not on POSIX: no lock (renames stay atomic)
    fcntl = None

CACHE_ENV = "WAVE_PREVIEW_NMPC_CACHE"
FLAGS = ("-O2", "-fPIC", "-shared")
COMPILE_TIMEOUT = 600.0     # s; a hung compiler is an error, not a hung simulation


class CodegenError(RuntimeError):
    """Generating, compiling or caching a library failed."""


def cache_dir() -> Path:
    """The cache folder (module docstring); not created here."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser() / "wave-preview-nmpc"


def compiler() -> Optional[Sequence[str]]:
    """The C compiler command (``$CC`` split as a shell would, else gcc, else cc), or None."""
    cc = os.environ.get("CC")
    if cc:
        try:
            words = shlex.split(cc)
        except ValueError as e:
            raise CodegenError(f"CC={cc!r} is not a command line: {e}") from None
        return words if words and shutil.which(words[0]) else None
    for name in ("gcc", "cc"):
        path = shutil.which(name)
        if path:
            return [path]
    return None


def generate_source(functions: Iterable, name: str) -> str:
    """The C source of ``functions`` (``casadi.Function``), each exported under its name."""
    import casadi
    try:
        with tempfile.TemporaryDirectory(prefix="casadi_codegen_") as tmp:
            gen = casadi.CodeGenerator(f"{name}.c")
            for f in functions:
                gen.add(f)
            path = gen.generate(tmp + os.sep)
            return Path(path).read_text()
    except (RuntimeError, OSError) as e:
        raise CodegenError(f"generating C for {name} failed: {e}") from e


def fallback_dir() -> Path:
    """The private folder used when the configured one is not private."""
    return private_folders.fallback_root()


def private_cache_dir() -> Path:
    """The cache folder, created private (0700) if missing; a folder others could write (or
    replace) falls back to :func:`fallback_dir` with a warning
    (:func:`components.private_folders.private_folder`)."""
    folder = cache_dir()
    try:
        return private_folders.private_folder(folder, fallback_dir(), "compile cache")
    except private_folders.FolderRefused as e:
        raise CodegenError(str(e)) from e
    except OSError as e:
        raise CodegenError(f"cannot write the compiled library to {folder}: {e}") from e


_sha256 = private_folders.sha256


def verify(target: Path, key: str) -> Optional[str]:
    """None when ``target`` is the library of ``key`` with the checksum recorded beside it
    when it was built; else why not ("missing" when there is no library)."""
    if not target.is_file():
        return "missing"
    try:
        record = json.loads(target.with_suffix(".json").read_text())
    except (OSError, ValueError):
        return "it has no valid record of its key and SHA-256"
    if not isinstance(record, dict) or record.get("key") != key:
        return "it was built for another configuration (its record has another key)"
    if record.get("sha256") != _sha256(target):
        return "its SHA-256 does not match its record (truncated or modified)"
    return None


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive lock on ``path`` (created), held for the block."""
    with open(path, "a") as f:
        if fcntl is not None:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            if fcntl is not None:
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def library(source: str, name: str, flags: Sequence[str] = (), libs: Sequence[str] = ()) -> Path:
    """The shared library compiled from ``source`` with ``FLAGS`` and then ``flags``, linked
    with ``libs`` (after the source): from the cache once verified, or compiled into it
    (module docstring)."""
    import casadi
    cc = compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set CC, or install gcc)")
    flags = (*FLAGS, *flags)
    words = [source, " ".join(cc), " ".join(flags), casadi.__version__, platform.machine()]
    if libs:
        words.append(" ".join(libs))
    key = hashlib.sha256("\0".join(words).encode()).hexdigest()
    folder = private_cache_dir()
    stem = f"{name}_{key[:24]}"
    target = folder / f"{stem}.so"
    try:
        with _locked(folder / f"{stem}.lock"):
            why = verify(target, key)
            if why is None:
                return target
            if why != "missing":
                warnings.warn(f"the cached library {target} is not loaded: {why}; rebuilding it",
                              RuntimeWarning, stacklevel=2)
            with tempfile.TemporaryDirectory(prefix=f".{name}_", dir=folder) as tmp:
                src = Path(tmp) / f"{name}.c"
                src.write_text(source)
                out = Path(tmp) / f"{name}.so"
                cmd = [*cc, *flags, str(src), "-o", str(out), *libs, "-lm"]
                try:
                    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT)
                except subprocess.TimeoutExpired:
                    raise CodegenError(f"{' '.join(cmd)} took more than {COMPILE_TIMEOUT:g} s") from None
                if proc.returncode != 0 or not out.is_file():
                    tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
                    raise CodegenError(f"{' '.join(cmd)} failed (exit {proc.returncode}): "
                                       + " | ".join(tail))
                record = Path(tmp) / f"{name}.json"
                record.write_text(json.dumps({"name": name, "key": key, "sha256": _sha256(out),
                                              "bytes": out.stat().st_size}) + "\n")
                os.replace(out, target)
                os.replace(record, target.with_suffix(".json"))
    except OSError as e:
        raise CodegenError(f"cannot write the compiled library to {folder}: {e}") from e
    return target


def discard(path: Path, why: str = "") -> None:
    """Remove a cached library that would not load (it is rebuilt on the next request), with
    a warning saying why (the first line of the loader's error)."""
    why = (why.strip().splitlines() or [""])[0][:200]
    warnings.warn(f"the cached library {path} could not be loaded{': ' + why if why else ''}; rebuilding it",
                  RuntimeWarning, stacklevel=2)
    for p in (Path(path), Path(path).with_suffix(".json")):
        try:
            p.unlink()
        except OSError:
            pass
