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
* a library is compiled into a private temporary file in the cache folder and renamed into
  place, so processes sharing the cache (a study's worker pool) never see a partial file;
* nothing is ever removed but an unloadable library: the folder may be deleted at any time
  (libraries are 0.2-0.6 MB each; a compile killed midway can leave a ``.name_*`` folder).

Every failure (no compiler, a compiler error, an unwritable cache) raises
:class:`CodegenError` saying what failed; the caller decides on the fallback.
"""
from __future__ import annotations

import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Iterable, Optional, Sequence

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


def library(source: str, name: str) -> Path:
    """The shared library compiled from ``source``: from the cache, or compiled into it."""
    import casadi
    cc = compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set CC, or install gcc)")
    key = hashlib.sha256("\0".join([source, " ".join(cc), " ".join(FLAGS), casadi.__version__,
                                    platform.machine()]).encode()).hexdigest()[:24]
    folder = cache_dir()
    target = folder / f"{name}_{key}.so"
    try:
        if target.is_file():
            return target
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix=f".{name}_", dir=folder) as tmp:
            src = Path(tmp) / f"{name}.c"
            src.write_text(source)
            out = Path(tmp) / f"{name}.so"
            cmd = [*cc, *FLAGS, str(src), "-o", str(out), "-lm"]
            try:
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT)
            except subprocess.TimeoutExpired:
                raise CodegenError(f"{' '.join(cmd)} took more than {COMPILE_TIMEOUT:g} s") from None
            if proc.returncode != 0 or not out.is_file():
                tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
                raise CodegenError(f"{' '.join(cmd)} failed (exit {proc.returncode}): "
                                   + " | ".join(tail))
            os.replace(out, target)
    except OSError as e:
        raise CodegenError(f"cannot write the compiled library to {folder}: {e}") from e
    return target


def discard(path: Path) -> None:
    """Remove a cached library that would not load (it is rebuilt on the next request)."""
    try:
        Path(path).unlink()
    except OSError:
        pass
