"""What a Dask worker does with one run of a study (:mod:`orchestrator.study.execution`).

A run's job (:func:`orchestrator.study.planning.task`) is plain data: the scenario with its
FMUs named by model identifier, and the FMUs themselves as bytes keyed by their SHA-256
(scattered once per study to every worker). The worker needs nothing but this package:

* FMU cache: each FMU is written once per content hash and machine into
  :func:`fmu_cache_dir` with a temporary name and an atomic rename, and every run of that
  FMU loads the same file, once its full SHA-256 is checked. The folder is private to the
  user (0700; refused for a private fallback when others can write it), as the NMPC's.
* NMPC library: :mod:`components.control.codegen` compiles it once per machine into its
  disk cache (keyed by the hash of the generated C source, locked between processes), so
  the first NMPC run on a machine compiles and the others load; a worker machine needs a
  C compiler (``cc`` or ``$CC``) and CasADi, as any machine running the NMPC FMU.
* Isolation: each run is a fresh Python process (``python -m orchestrator.study.worker``)
  started by the worker task, which waits for it. Why (docs/architecture.md, "Study
  execution", measured with ``benchmarks/worker_soak.py``): pythonfmu FMUs cannot be
  unloaded and may abort a process at exit, so a run that takes its process down must take
  only itself. The child dies with its worker (``PR_SET_PDEATHSIG``: SIGTERM, which the
  master turns into an "interrupted" run that still cleans its extraction folder), and the
  worker task stops it when the study is stopped (the Dask event ``stop_event``).
* Results: the child writes the run's folder into a private temporary folder; the task
  returns its files as bytes, and the client writes them into the study folder (so a
  worker on another machine needs no shared file system).

A child that exits without a result (a crash, a signal) gives status "crashed" with its
exit status; the client retries such a run once.
"""
from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Dict, Optional

FMU_CACHE_ENV = "WAVE_PREVIEW_NMPC_FMU_CACHE"
_PR_SET_PDEATHSIG = 1
_SCRATCH_PREFIX = "wave_nmpc_run_"


def fmu_cache_dir() -> Path:
    """``$WAVE_PREVIEW_NMPC_FMU_CACHE``, else ``fmus/`` in the NMPC's compile cache folder
    (``$XDG_CACHE_HOME/wave-preview-nmpc``, :func:`components.control.codegen.cache_dir`);
    not created here."""
    if os.environ.get(FMU_CACHE_ENV):
        return Path(os.environ[FMU_CACHE_ENV]).expanduser()
    from components.control.codegen import cache_dir

    return cache_dir() / "fmus"


def private_fmu_cache() -> Path:
    """:func:`fmu_cache_dir`, created private (0700); refused when others can write or
    replace it, for ``<tempdir>/wave-preview-nmpc-<uid>/fmus`` (with a warning), as the
    NMPC's compile cache (:mod:`components.private_folders`)."""
    from components import private_folders

    return private_folders.private_folder(fmu_cache_dir(), private_folders.fallback_root() / "fmus",
                                          "FMU cache")


def cached_fmu(digest: str, blob: bytes, notes: Optional[list] = None) -> Path:
    """The cached FMU file of content hash ``digest``, verified by its full SHA-256 before it
    is used: written from ``blob`` (atomically) when missing or when the file there is not
    that FMU (a note is appended to ``notes`` then: planted, truncated or modified)."""
    import hashlib
    import warnings

    from components.private_folders import sha256

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        folder = private_fmu_cache()
    if notes is not None:
        notes.extend(str(w.message) for w in caught)
    target = folder / f"{digest}.fmu"
    if target.is_file():
        if sha256(target) == digest:
            return target
        if notes is not None:
            notes.append(f"the cached FMU {target} is not the FMU of that SHA-256 (planted, truncated or "
                         f"modified): replaced by the study's copy")
    if hashlib.sha256(blob).hexdigest() != digest:
        raise ValueError(f"FMU bytes do not match their hash {digest[:12]}... (corrupted in transit)")
    from ..observers import write_atomic

    write_atomic(target, blob, mode=0o600)    # a concurrent run sees the old file or the whole new one
    return target


def localise(task: Dict[str, Any], blobs: Dict[str, bytes], hashes: Dict[str, str],
             notes: Optional[list] = None) -> Dict[str, Any]:
    """The task with each FMU (model identifier) pointing at this machine's cached copy."""
    task = json.loads(json.dumps(task))
    for inst, name in task.get("fmus", {}).items():
        digest = hashes[name]
        task["data"]["fmus"][inst]["fmu"] = str(cached_fmu(digest, blobs[digest], notes))
    return task


def run_in_process(task: Dict[str, Any]) -> Dict[str, Any]:
    """Run one job in this process (the child's work; also what an in-worker run would be).
    Never raises: an exception becomes status "error" with its message."""
    from .. import scenario as sc

    t0 = time.perf_counter()
    out_dir = Path(task["out_dir"])
    base = {"key": task["key"], "folder": str(out_dir), "pid": os.getpid()}
    try:
        from ..run import run

        scenario = sc.parse(task["data"], default_name=task["key"], base_dir=Path(task["base_dir"]),
                            source=Path(task["source"]))
        outcome = run(scenario, out_dir=out_dir, quiet=True, figures=task["figures"], log=None)
        res = outcome.result
        return {**base, "status": res.status, "message": res.message, "signal": res.signal,
                "failed_instance": res.failed_instance, "failed_time": res.failed_time,
                "wall_s": time.perf_counter() - t0, "loop_s": res.wall.get("loop"),
                "loop_cpu_s": res.wall.get("loop_cpu")}
    except KeyboardInterrupt as exc:   # a signal before the run touched its folder (orchestrator.signals)
        # "interrupted", as a run stopped between two steps: its process was started (the
        # study records it so, and does not keep it)
        sig = getattr(exc, "signal", signal.SIGINT)
        return {**base, "status": "interrupted", "signal": sig, "wall_s": time.perf_counter() - t0,
                "message": f"interrupted by {signal.Signals(sig).name} before the run started; nothing was simulated"}
    except Exception as exc:   # noqa: BLE001 - any failure of one run must not stop the study
        return {**base, "status": "error", "message": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(), "wall_s": time.perf_counter() - t0}


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the worker that started it dies (Linux),
    held back (blocked) until the child's handlers are in place (:func:`main`): a SIGTERM
    while Python starts would otherwise end it at once, with its scratch folder left."""
    signal.pthread_sigmask(signal.SIG_BLOCK, (signal.SIGINT, signal.SIGTERM))
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    # Not in the worker's process group: a Ctrl-C at the client's terminal reaches the
    # client, which stops the study; the runs are stopped by it, not by the terminal.
    os.setsid()


def run_in_subprocess(task: Dict[str, Any], should_stop: Optional[Callable[[], bool]] = None,
                      poll: float = 0.5) -> Dict[str, Any]:
    """Run one job in a fresh Python process; return its result and the run folder's files
    (``files``: relative path -> bytes). ``should_stop()`` true: the child gets SIGTERM (it
    stops between two steps and ends "interrupted")."""
    t0 = time.perf_counter()
    remove_stale_scratch()
    scratch = Path(tempfile.mkdtemp(prefix=f"{_SCRATCH_PREFIX}{os.getpid()}_"))
    try:
        job = dict(task, out_dir=str(scratch / "run"))
        (scratch / "task.json").write_text(json.dumps(job))
        cmd = [sys.executable, "-m", "orchestrator.study.worker", str(scratch / "task.json"),
               str(scratch / "result.json"), str(os.getpid())]
        env = run_environment(dict(os.environ, TMPDIR=str(scratch)))   # FMU extraction goes there too
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, preexec_fn=_die_with_parent, env=env)
        stopped = False
        try:
            while True:
                try:
                    proc.wait(timeout=poll)
                    break
                except subprocess.TimeoutExpired:
                    if not stopped and should_stop is not None and should_stop():
                        proc.send_signal(signal.SIGTERM)
                        stopped = True
        finally:
            if proc.poll() is None:       # the task itself is being torn down
                proc.kill()
                proc.wait()
        err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
        base = {"key": task["key"], "pid": proc.pid, "exit_code": proc.returncode,
                "wall_s": time.perf_counter() - t0, "host": os.uname().nodename}
        try:
            result = json.loads((scratch / "result.json").read_text())
        except (OSError, ValueError):
            code = proc.returncode
            how = (f"killed by {signal.Signals(-code).name}" if code < 0 and -code in signal.Signals._value2member_map_
                   else f"exit status {code}")
            return {**base, "status": "crashed", "files": {},
                    "message": f"the run's process ended without a result ({how})" + (
                        f": {err.strip().splitlines()[-1][:300]}" if err.strip() else "")}
        result.update(base)
        result["files"] = _read_folder(scratch / "run")
        result.pop("folder", None)
        return result
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def remove_stale_scratch(prefix: str = _SCRATCH_PREFIX) -> list:
    """Remove the scratch folders (``<tempdir>/<prefix><pid>_*``) of processes of this user
    that no longer exist (a worker killed with its client cannot remove its own; the next
    study on the machine does)."""
    removed = []
    root = Path(tempfile.gettempdir())
    try:
        entries = list(root.iterdir())
    except OSError:
        return removed
    for path in entries:
        if not path.name.startswith(prefix):
            continue
        pid = path.name[len(prefix):].split("_", 1)[0]
        try:
            if not pid.isdigit() or path.stat().st_uid != os.getuid():
                continue
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(path, ignore_errors=True)
            removed.append(str(path))
        except OSError:
            continue
    return removed


def run_environment(env: Dict[str, str]) -> Dict[str, str]:
    """The environment of a run's process: the worker's, without what Dask's nanny set for
    its worker processes (``distributed.nanny.pre-spawn-environ``: OMP_NUM_THREADS=1,
    MKL_NUM_THREADS=1, OPENBLAS_NUM_THREADS=1, ...). The BLAS thread count changes the
    order of floating-point sums (the DSWP's least squares), so with those a study's run
    would differ in the last digits from the same scenario run on its own."""
    try:
        import dask

        injected = dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {}
    except Exception:   # noqa: BLE001 - no Dask here: nothing was injected
        injected = {}
    for key, value in injected.items():
        if key in env and env[key] == str(value):
            del env[key]
    return env


def _read_folder(folder: Path) -> Dict[str, bytes]:
    if not folder.is_dir():
        return {}
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def dask_task(task: Dict[str, Any], hashes: Dict[str, str], stop_event: Optional[str] = None,
              **blobs: bytes) -> Dict[str, Any]:
    """The function the Dask workers run: ``blobs`` are the FMUs' bytes by content hash
    (keyword ``fmu_<hash>``, resolved by Dask from the scattered data)."""
    by_hash = {k[len("fmu_"):]: v for k, v in blobs.items()}
    notes: list = []
    try:
        job = localise(task, by_hash, hashes, notes)
    except Exception as exc:   # noqa: BLE001 - reported as the run's error
        return {"key": task["key"], "status": "error", "message": f"{type(exc).__name__}: {exc}", "files": {},
                "warnings": list(dict.fromkeys(notes))}
    check = None
    if stop_event is not None:
        from distributed import Event

        event = Event(stop_event)

        def check() -> bool:
            try:
                return event.is_set()
            except Exception:   # noqa: BLE001 - the scheduler gone: the study is over
                return True

        if check():     # the study was stopped before this run started: it is not started
            return {"key": task["key"], "status": "not run", "message": "", "files": {}}
    result = run_in_subprocess(job, should_stop=check)
    if notes:
        result["warnings"] = list(dict.fromkeys(notes))
    return result


def main(argv=None) -> int:
    """The child: run the job in ``argv[0]`` (JSON), write its result to ``argv[1]``;
    ``argv[2]``: the pid of the worker that started it. SIGINT and SIGTERM are deferred for
    the child's whole life (:mod:`orchestrator.signals`; the worker started it with both
    blocked, so one that came first is delivered here, to the handlers)."""
    from ..signals import SIGNALS, deferred

    with deferred():
        signal.pthread_sigmask(signal.SIG_UNBLOCK, SIGNALS)
        return _child(sys.argv[1:] if argv is None else argv)


def _child(argv) -> int:
    import atexit

    # The worker's pid as it was when it started this process: if it died while Python was
    # starting, this process has been re-parented already.
    scratch = Path(argv[0]).parent
    parent = int(argv[2]) if len(argv) > 2 else os.getppid()

    def orphaned_cleanup() -> None:
        # Registered first, so it runs last (after the FMU extraction folder is removed):
        # a child whose worker died removes its own scratch folder, which the worker's task
        # would have removed.
        if os.getppid() != parent:
            shutil.rmtree(scratch, ignore_errors=True)

    atexit.register(orphaned_cleanup)
    from ..signals import at_abort

    at_abort(orphaned_cleanup)      # the master's watchdog leaves through os._exit
    task = json.loads(Path(argv[0]).read_text())
    result = run_in_process(task)
    tmp = Path(argv[1]).with_suffix(".tmp")
    tmp.write_text(json.dumps(result, default=str))
    os.replace(tmp, argv[1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
