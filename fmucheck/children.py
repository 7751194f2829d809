"""Child processes of the checker: the Python probes (``probe.py``) and the plain C host.

A child sees only the third-party site-packages (no site processing, no ``PYTHON*``
variables, a working directory outside the checkout), as a tool that never heard of this
project would. It runs in its own session so that a timeout kills it and anything it started.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

PROBE = Path(__file__).resolve().parent / "probe.py"


@dataclass
class Child:
    """What a child process left behind."""

    answer: Optional[Dict[str, Any]]
    returncode: Optional[int]  # None after a timeout
    phase: str                 # the last progress line
    stderr_tail: str
    seconds: float

    @property
    def exit_text(self) -> str:
        if self.returncode is None:
            return "timed out"
        if self.returncode < 0:
            try:
                return signal.Signals(-self.returncode).name
            except ValueError:
                return f"signal {-self.returncode}"
        return f"exit {self.returncode}"

    def died(self) -> str:
        """A one-line account of a child that gave no answer."""
        what = "timed out" if self.returncode is None else f"died ({self.exit_text})"
        tail = f": {self.stderr_tail}" if self.stderr_tail else ""
        return f"the process {what} during '{self.phase}'{tail}"


def site_dirs() -> List[str]:
    """The third-party package folders of this interpreter (where fmpy and numpy live)."""
    import fmpy
    import numpy
    dirs = [str(Path(m.__file__).resolve().parent.parent) for m in (fmpy, numpy)]
    dirs += [sysconfig.get_paths()[k] for k in ("purelib", "platlib")]
    dirs += [p for p in sys.path if Path(p).name in ("site-packages", "dist-packages") and Path(p).is_dir()]
    out: List[str] = []
    for d in dirs:
        if d not in out and Path(d).is_dir():
            out.append(d)
    return out


def child_env(extra: Optional[Dict[str, str]] = None) -> Dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env["PYTHONPATH"] = os.pathsep.join(site_dirs())
    env.update(extra or {})
    return env


def _run(cmd: List[str], cwd: Path, env: Dict[str, str], timeout: float) -> Tuple[Optional[int], str, str, float]:
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, errors="replace", start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
        rc: Optional[int] = proc.returncode
    except subprocess.TimeoutExpired:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        out, err = proc.communicate()
        rc = None
    return rc, out, err, time.perf_counter() - t0


def _tail(err: str) -> str:
    lines = [ln.strip() for ln in err.splitlines() if ln.strip()]
    if not lines:
        return ""
    last = lines[-1]
    return last if len(last) <= 120 else last[:117] + "..."


def run_probe(request: Dict[str, Any], workdir: Path, timeout: float) -> Child:
    """Run one probe of ``probe.py`` in a fresh interpreter."""
    workdir.mkdir(parents=True, exist_ok=True)
    req = workdir / f"request-{os.getpid()}-{time.monotonic_ns()}.json"
    req.write_text(json.dumps(request))
    cmd = [sys.executable, "-S", str(PROBE), str(req)]
    rc, out, err, seconds = _run(cmd, workdir, child_env(), timeout)
    answer, phase = None, "start of the process"
    for line in out.splitlines():
        if line.startswith("@ "):
            phase = line[2:]
        elif line.startswith("= "):
            answer = json.loads(line[2:])
    return Child(answer, rc, phase, _tail(err), seconds)


# ---------------------------------------------------------------------------- the C host

C_HOST = r"""
/* A plain FMI 2.0 co-simulation host: load, instantiate, initialise, step, terminate, free,
   unload, exit. Written by the FMU checker (the fmucheck package). */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%d] %s: ", (int)status, category ? category : "");
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

#define LOAD(T, name) T name = (T)dlsym(lib, #name); \
    if (!name) { printf("= missing symbol %s\n", #name); return 11; }
#define CALL(call, expr) do { fmi2Status s_ = (expr); if (s_ > fmi2Warning) { \
    printf("= %s returned status %d\n", call, (int)s_); fflush(stdout); return 12; } } while (0)

int main(int argc, char **argv) {
    if (argc != 7) { fprintf(stderr, "usage: host LIBRARY GUID RESOURCE_URI T0 H N\n"); return 2; }
    const char *path = argv[1], *guid = argv[2], *uri = argv[3];
    double t = atof(argv[4]), h = atof(argv[5]);
    int n = atoi(argv[6]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { printf("= dlopen failed: %s\n", dlerror()); return 10; }
    LOAD(fmi2InstantiateTYPE *, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
    LOAD(fmi2DoStepTYPE *, fmi2DoStep)
    LOAD(fmi2TerminateTYPE *, fmi2Terminate)
    LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    printf("@ fmi2Instantiate\n"); fflush(stdout);
    fmi2Component c = fmi2Instantiate("c_host", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    if (!c) { printf("= fmi2Instantiate returned NULL\n"); return 13; }
    CALL("fmi2SetupExperiment", fmi2SetupExperiment(c, fmi2False, 0.0, t, fmi2False, 0.0));
    CALL("fmi2EnterInitializationMode", fmi2EnterInitializationMode(c));
    CALL("fmi2ExitInitializationMode", fmi2ExitInitializationMode(c));
    printf("@ fmi2DoStep\n"); fflush(stdout);
    for (int k = 0; k < n; k++, t += h) CALL("fmi2DoStep", fmi2DoStep(c, t, h, fmi2True));
    CALL("fmi2Terminate", fmi2Terminate(c));
    printf("@ fmi2FreeInstance\n"); fflush(stdout);
    fmi2FreeInstance(c);
    printf("@ dlclose\n"); fflush(stdout);
    dlclose(lib);
    printf("= done\n@ process exit\n");
    fflush(stdout);
    return 0;
}
"""


def c_compiler() -> Optional[str]:
    for name in filter(None, (os.environ.get("CC"), "cc", "gcc", "clang")):
        found = shutil.which(name)
        if found:
            return found
    return None


def fmi_headers() -> Optional[Path]:
    """FMPy's bundled FMI 2.0 headers."""
    import fmpy
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    return d if (d / "fmi2Functions.h").is_file() else None


def libpython() -> Optional[Path]:
    """The shared libpython a plain host must preload for a pythonfmu FMU."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and (".so" in name or name.endswith(".dylib")):
            p = Path(libdir) / name
            if p.is_file():
                return p
    return None


def build_c_host(workdir: Path) -> Tuple[Optional[Path], str]:
    """Compile the C host; (path, "") or (None, why not)."""
    if not sys.platform.startswith("linux"):
        return None, f"the C host is written for Linux (this is {sys.platform})"
    cc = c_compiler()
    if cc is None:
        return None, "no C compiler found (CC, cc, gcc, clang)"
    headers = fmi_headers()
    if headers is None:
        return None, "FMPy's FMI headers (fmpy/c-code) not found"
    workdir.mkdir(parents=True, exist_ok=True)
    src = workdir / "c_host.c"
    exe = workdir / "c_host"
    src.write_text(C_HOST)
    # linked as real hosts are (libm, libpthread): an FMU may rely on the host for them
    proc = subprocess.run([cc, "-o", str(exe), str(src), f"-I{headers}", "-ldl", "-lm", "-lpthread"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        return None, f"{Path(cc).name} failed: {_tail(proc.stderr)}"
    return exe, Path(cc).name


def run_c_host(exe: Path, library: Path, guid: str, resources_uri: str, t0: float, h: float, n: int,
               workdir: Path, timeout: float, preload: Optional[Path]) -> Child:
    env = child_env({"LD_PRELOAD": str(preload), "PYTHONHOME": sys.base_prefix} if preload else None)
    rc, out, err, seconds = _run([str(exe), str(library), guid, resources_uri, repr(t0), repr(h), str(n)],
                                 workdir, env, timeout)
    answer, phase = None, "start of the process"
    for line in out.splitlines():
        if line.startswith("@ "):
            phase = line[2:]
        elif line.startswith("= "):
            text = line[2:]
            answer = {"freed": True} if text == "done" else {"failed": {"call": text}}
    return Child(answer, rc, phase, _tail(err), seconds)
