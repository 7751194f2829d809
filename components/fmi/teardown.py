"""A clean process exit for any host of our pythonfmu FMUs (docs/known-issues.md).

pythonfmu 0.7.0's native wrapper (``binaries/<platform>/<model>.so``, the same in every
pythonfmu FMU) keeps the interpreter's owner in a C++ static, ``std::shared_ptr<PyState>
pyState``. Two defects follow at exit, and this module works around both from inside the FMU,
so that no host has to call anything beyond FMI 2.0:

1. ``exit()`` runs the C++ static destructors in reverse order of registration. ``pyState``
   was registered when the wrapper was loaded, before CasADi (imported by the model) and its
   plugins registered theirs, so CasADi's statics die first; then ``~PyState`` finalises an
   interpreter that the wrapper started itself (a C/C++ host) and Python destroys the CasADi
   objects still alive: a segfault in ``Py_FinalizeEx``.
2. The wrapper's ELF destructor (``onLibraryUnload``) then calls its exported
   ``finalizePythonInterpreter()``, which assigns ``pyState = nullptr`` to the already
   destroyed shared pointer and so decrements a word in freed memory: heap corruption that
   glibc may report later ("corrupted double-linked list"), in any host. The same happens
   when a host unloads the library (FMPy's ``freeInstance``).

The remedy, :func:`protect_exit`, keeps each loaded pythonfmu library loaded for the rest of
the process (one extra ``dlopen`` reference) and registers its ``finalizePythonInterpreter``
with the C library's ``__cxa_atexit``. Registered late (it is called again after each
instance is initialised and terminated), it runs at ``exit()`` *before* the static destructors
of CasADi and of the wrapper: the interpreter is finalised while everything it references is
alive, and ``pyState`` is empty when the destructors reach it. In a Python host the
interpreter is already finalised by then and the call only releases the empty owner.

:func:`release` drops what the package itself keeps (the shared CasADi caches, see
:mod:`components.caches`) when the last instance goes, so that a host that unloads
nothing and finalises late holds no CasADi object either.
"""
from __future__ import annotations

import ctypes
import gc
import os
import sys
from typing import Dict, Optional

from .. import caches

_PINNED: Dict[str, ctypes.CDLL] = {}    # path -> the library, kept loaded for the process
_NOT_PYTHONFMU: set = set()             # paths already found not to be pythonfmu wrappers
_LIBC: Optional[ctypes.CDLL] = None


def _libc() -> Optional[ctypes.CDLL]:
    global _LIBC
    if _LIBC is None:
        try:
            lib = ctypes.CDLL(None)
            lib.__cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
            lib.__cxa_atexit.restype = ctypes.c_int
            _LIBC = lib
        except (OSError, AttributeError):
            return None
    return _LIBC


def _loaded_shared_objects():
    try:
        with open("/proc/self/maps") as f:
            lines = f.readlines()
    except OSError:
        return []
    paths = []
    for line in lines:
        parts = line.split(None, 5)
        if len(parts) == 6:
            path = parts[5].strip()
            if path.endswith(".so") and path not in paths:
                paths.append(path)
    return paths


def pythonfmu_libraries() -> Dict[str, ctypes.CDLL]:
    """Every pythonfmu wrapper library loaded in this process (path -> pinned handle)."""
    if not sys.platform.startswith("linux"):
        return {}
    for path in _loaded_shared_objects():
        if path in _PINNED or path in _NOT_PYTHONFMU:
            continue
        try:
            # RTLD_NOLOAD: a handle to the copy already mapped, never a new load.
            lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        except OSError:
            _NOT_PYTHONFMU.add(path)
            continue
        if hasattr(lib, "finalizePythonInterpreter") and hasattr(lib, "fmi2Instantiate"):
            _PINNED[path] = lib          # the extra reference keeps it mapped until exit
        else:
            _NOT_PYTHONFMU.add(path)
            _dlclose(lib)
    return dict(_PINNED)


def _dlclose(lib: ctypes.CDLL) -> None:
    try:
        import _ctypes
        _ctypes.dlclose(lib._handle)
    except (ImportError, AttributeError, OSError):
        pass


_REGISTERED_AT: Dict[str, int] = {}     # path -> how many other libraries were loaded then


def protect_exit() -> int:
    """Register every loaded pythonfmu library's ``finalizePythonInterpreter`` to run at
    ``exit()`` ahead of the C++ static destructors (module docstring); return how many
    registrations were made.

    A library is registered when it is first seen, and again only when other shared
    libraries (CasADi's plugins, a compiled NLP) were loaded since its last registration:
    ``exit()`` runs handlers last-registered-first, so the registration must come after
    theirs. New FMU libraries alone add nothing for the others, so a long-lived process that
    loads many FMU copies makes a bounded number of registrations."""
    libc = _libc()
    if libc is None:
        return 0
    n = 0
    for path, lib in pythonfmu_libraries().items():
        if _REGISTERED_AT.get(path, -1) >= len(_NOT_PYTHONFMU):
            continue
        address = ctypes.cast(lib.finalizePythonInterpreter, ctypes.c_void_p).value
        if address and libc.__cxa_atexit(address, None, None) == 0:
            _REGISTERED_AT[path] = len(_NOT_PYTHONFMU)
            n += 1
    return n


def release() -> None:
    """Drop the package's shared CasADi objects and collect what the instances left behind."""
    caches.clear()
    gc.collect()
