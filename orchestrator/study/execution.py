"""Running a study's plan on Dask distributed (docs/architecture.md, "Study execution").

Executor: by default a :class:`distributed.LocalCluster` of ``study.workers`` worker
processes (one thread each, bound to 127.0.0.1, the dashboard on loopback when bokeh is
installed, else off); with ``scheduler`` (``--scheduler ADDRESS`` or ``[study] scheduler``)
the runs go to that running Dask cluster. The plan, the runs and so the tables are the same
either way; ``executor`` in study.json records which one ran (kind, scheduler address,
workers).

Data flow: the client builds the FMUs once (:func:`planning.prepare_fmus`), checks every
(controller, case) scenario, scatters the FMUs' bytes to every worker (keyed by SHA-256;
each worker caches them on disk, :mod:`orchestrator.study.worker`) and submits one task per
run, the costliest first. Each run is a fresh process on its worker; its folder's files come
back with its result and the client writes ``runs/<key>/`` (through a temporary folder and
a rename) and then study.json (atomically) as each run completes, so study.json is always
consistent: every run is "ok"/"failed"/"error" (done), "reused", "interrupted" or
"not run".

Faults: a run whose process ends without a result ("crashed") or whose worker is lost is
submitted once more, then recorded "error"; the others go on. Ctrl-C or SIGTERM stops the
study: the queued runs are cancelled at once, the running ones are told to stop (a Dask
event their tasks poll; they end "interrupted" and are not kept), study.json is written and
the local cluster is closed. SIGKILL of the client: study.json is the last one written, the
local workers die with the client (``PR_SET_PDEATHSIG``) and their runs with them.
``--reuse`` resumes every interrupted study.
"""
from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import time
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

from .planning import (Study, StudyError, StudyInterrupted, fmu_content_hash, fmu_names, fmu_source_hash,
                       parse_run, plan, prepare_fmus, run_record, select, task as make_task)

DONE = ("ok", "failed", "error")


@dataclass
class StudyOutcome:
    study: Study
    out_dir: Path
    runs: List[Dict[str, Any]]
    wall_s: float
    report_files: List[Path] = field(default_factory=list)
    executor: Dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(r["status"] in ("ok", "reused") for r in self.runs)


def _identity(record: Dict[str, Any]) -> Tuple[str, Dict[str, Any]]:
    """What makes two runs the same run: the scenario with each FMU named by its file (the
    study's copies live in its own folder) and the source hashes of the FMUs it uses, so a run
    copied from another study's folder with the same scenario and FMUs is reusable too."""
    scenario = json.loads(json.dumps(record.get("scenario")))
    used = set()
    for slot in (scenario.get("fmus") or {}).values() if isinstance(scenario, dict) else ():
        if isinstance(slot, dict) and isinstance(slot.get("fmu"), str):
            slot["fmu"] = Path(slot["fmu"]).name
            used.add(Path(slot["fmu"]).stem)
    hashes = {n: h for n, h in (record.get("fmu_hashes") or {}).items() if n in used}
    return json.dumps(scenario, sort_keys=True), hashes


def _reusable(folder: Path, record: Dict[str, Any]) -> bool:
    try:
        previous = json.loads((folder / "run.json").read_text())
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    return (summary.get("status") == "ok" and _identity(previous) == _identity(record)
            and (folder / "timeseries.csv").is_file())


# ---------------------------------------------------------------------------- progress
class Progress:
    """A bar over the runs: done (ok), failed, reused, running, and the time left estimated
    from the cost-weighted share of the runs done so far in this session."""

    def __init__(self, total: int, costs: Dict[str, float], say: Callable[[str], None], width: int = 24):
        self.total, self.costs, self.say, self.width = total, costs, say, width
        self.ok = self.failed = self.reused = self.running = 0
        self.t0 = time.monotonic()
        self.done_cost = 0.0
        self.todo_cost = sum(costs.values())

    def update(self, key: str, status: str, wall_s: Optional[float] = None) -> None:
        if status == "reused":
            self.reused += 1
        elif status == "ok":
            self.ok += 1
        else:
            self.failed += 1
        if status != "reused":
            self.done_cost += self.costs.get(key, 1.0)
        self.say(self.line() + f"  {key}: {status}" + (f" ({wall_s:.1f} s)" if wall_s is not None else ""))

    def line(self) -> str:
        n = self.ok + self.failed + self.reused
        filled = int(round(self.width * n / self.total)) if self.total else self.width
        bar = "#" * filled + "." * (self.width - filled)
        left = "?"
        if self.done_cost > 0 and self.todo_cost > self.done_cost:
            el = time.monotonic() - self.t0
            left = _duration(el * (self.todo_cost - self.done_cost) / self.done_cost)
        elif n == self.total:
            left = "0 s"
        return (f"[{bar}] {n}/{self.total} runs ({self.ok} ok, {self.failed} failed, {self.reused} reused, "
                f"{self.running} running), ~{left} left")


def _duration(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else (f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s} s")


# ---------------------------------------------------------------------------- executor
def _die_with_client() -> None:
    """Run in each local worker process: killed when the client process dies (Linux), and
    deaf to the terminal's Ctrl-C (it reaches the whole process group; the client stops
    the runs itself, so a worker must not die before its run's process has stopped)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:          # not the worker's main thread: left as it is
        pass


def _has_bokeh() -> bool:
    try:
        import bokeh  # noqa: F401 - the dashboard needs it
    except ImportError:
        return False
    return True


def _answers(url: str, timeout: float = 2.0) -> bool:
    """True if an HTTP GET of ``url`` succeeds (status 200)."""
    import urllib.error
    import urllib.request
    try:
        with urllib.request.urlopen(url, timeout=timeout) as response:
            return response.status == 200
    except (urllib.error.URLError, OSError, ValueError):
        return False


DASK_PREFIX = "wave_nmpc_dask_"


def _reaper(folder: str):
    """A small process that removes ``folder`` once this one has ended, however it ended (a
    SIGKILL too): it waits for the end of its stdin, a pipe only this process writes to.
    Its own session, so that a Ctrl-C at the terminal does not stop it first."""
    import subprocess
    import sys

    code = "import shutil, sys; sys.stdin.buffer.read(); shutil.rmtree(sys.argv[1], ignore_errors=True)"
    try:
        return subprocess.Popen([sys.executable, "-S", "-c", code, folder], stdin=subprocess.PIPE,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    except OSError:
        return None


CONNECT_TIMEOUT = 10.0      # s: to connect to a scheduler, and for it to answer as one
_HANDSHAKE_MAX = 1 << 20    # bytes: a Dask handshake is about 60


def _host_port(address: str):
    """(host, port) of a ``[tcp://]host:port`` address (planning checked its form)."""
    rest = address.split("://", 1)[-1]
    host, _, port = rest.rpartition(":")
    return host.strip("[]"), int(port)


def _probe(address: str, timeout: float) -> None:
    """Raise :class:`StudyError` unless the server at a ``tcp://`` address answers as a Dask
    scheduler: on a connection it sends its handshake at once (8 bytes of length, then a
    short msgpack message). Anything else (an HTTP server, the dashboard's port, an SSH
    server) is named here, before Dask's client, which would wait for ever or try to
    allocate what a stranger's first bytes say. Other schemes (``tls://``) are left to the
    client, under :func:`_connect`'s deadline."""
    import socket
    import struct

    if "://" in address and not address.startswith("tcp://"):
        return
    host, port = _host_port(address)
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as exc:
        raise StudyError(f"cannot reach the Dask scheduler {address!r}: {exc.strerror or exc}") from None
    data, deadline = b"", time.monotonic() + timeout
    with sock:
        try:
            while len(data) < 8 or len(data) < 8 + min(struct.unpack("<Q", data[:8])[0], _HANDSHAKE_MAX):
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                sock.settimeout(left)
                chunk = sock.recv(4096)
                if not chunk:
                    break
                data += chunk
                if len(data) >= 8 and not 0 < struct.unpack("<Q", data[:8])[0] <= _HANDSHAKE_MAX:
                    break
        except OSError:
            pass
    what = f"{address!r} is not a Dask scheduler"
    if not data:
        raise StudyError(f"{what}: it sent nothing within {timeout:g} s of the connection (a scheduler sends "
                         f"its handshake at once; is it an HTTP server, or the dashboard's port?)")
    if len(data) < 8 or not 0 < struct.unpack("<Q", data[:8])[0] <= _HANDSHAKE_MAX or b"compression" not in data:
        raise StudyError(f"{what}: it answered {data[:40]!r}")


def _connect(address: str, timeout: float):
    """A Dask client of the scheduler at ``address``, or :class:`StudyError` saying why not,
    within about twice ``timeout`` however the server behaves."""
    import threading

    from distributed import Client

    _probe(address, timeout)
    box: Dict[str, Any] = {}

    def connect():
        try:
            box["client"] = Client(address, timeout=f"{timeout:g}s")
        except BaseException as exc:   # noqa: BLE001 - reported below
            box["error"] = exc

    thread = threading.Thread(target=connect, name="wave-nmpc-dask-connect", daemon=True)
    thread.start()
    thread.join(2 * timeout + 5)
    if thread.is_alive():
        raise StudyError(f"the Dask scheduler {address!r} did not complete the connection within "
                         f"{2 * timeout + 5:g} s")
    if "error" in box:
        exc = box["error"]
        raise StudyError(f"cannot reach the Dask scheduler {address!r}: {type(exc).__name__}: "
                         f"{str(exc).splitlines()[0][:300] if str(exc) else ''}") from None
    return box["client"]


def scheduler_lost(client, exc: BaseException) -> bool:
    """True when ``exc`` (from a future's result) means the client lost its scheduler."""
    if getattr(exc, "reason", None) == "scheduler-connection-lost":
        return True
    return getattr(client, "status", "running") in ("connecting", "closing", "closed")


class Executor:
    """A Dask client on a local cluster (``scheduler`` None) or on a running scheduler."""

    def __init__(self, workers: int, scheduler: Optional[str] = None, say=lambda m: None):
        import dask
        from distributed import Client, LocalCluster

        self.cluster = None
        self.local_dir: Optional[str] = None
        self.stop_names: List[str] = []
        self.lost = False
        self._reaper = None
        self.kind = "external" if scheduler else "local"
        if scheduler is None:
            # One retry of a task whose worker died (Dask's own count); ours is on top.
            import tempfile

            # The workers' own folder, removed with the cluster (Dask leaves its default,
            # <tmp>/dask-scratch-space, behind), and by a reaper process if this one is
            # killed; a folder of a dead client that a reaper missed goes at the next study.
            from .worker import remove_stale_scratch

            remove_stale_scratch(DASK_PREFIX)
            self.local_dir = tempfile.mkdtemp(prefix=f"{DASK_PREFIX}{os.getpid()}_")
            self._reaper = _reaper(self.local_dir)
            with dask.config.set({"distributed.scheduler.allowed-failures": 1, "temporary-directory": self.local_dir,
                                  "distributed.worker.daemon": False}):
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                            host="127.0.0.1",
                                            # The scheduler's HTTP server (the dashboard when
                                            # bokeh is installed) on loopback, any free port;
                                            # None would bind :8787 on every interface.
                                            dashboard_address="127.0.0.1:0",
                                            silence_logs=40, local_directory=self.local_dir)
            self.client = Client(self.cluster)
            # Workers started before this call are covered (all of them: n_workers are
            # started by the constructor above).
            self.client.run(_die_with_client)
        else:
            self.client = _connect(scheduler, CONNECT_TIMEOUT)
        self.scheduler = self.client.scheduler.address
        self.dashboard = None
        try:
            served = (self.client.scheduler_info().get("services") or {}).get("dashboard")
            if served and (scheduler is not None or _has_bokeh()):
                link = self.client.dashboard_link
                # A scheduler without bokeh (or started with --no-dashboard) still serves
                # HTTP on that port, with no dashboard behind it: show the link only if it answers.
                self.dashboard = link if _answers(link) else None
        except Exception:   # noqa: BLE001 - no dashboard to show
            self.dashboard = None

    def describe(self) -> Dict[str, Any]:
        info = self.client.scheduler_info()
        workers = [{"address": a, "name": str(w.get("name")), "nthreads": w.get("nthreads"),
                    "host": w.get("host")} for a, w in sorted((info.get("workers") or {}).items())]
        return {"kind": self.kind, "scheduler": self.scheduler, "dashboard": self.dashboard,
                "workers": workers}

    def nthreads(self) -> int:
        return max(1, sum((self.client.nthreads() or {}).values()))

    def close(self) -> None:
        import logging

        quiet = logging.getLogger("distributed.client")
        level = quiet.level
        if self.lost:       # its attempts to reconnect would print tracebacks while it closes
            quiet.setLevel(logging.CRITICAL + 1)
        try:
            self.client.close(timeout=2 if self.lost else 10)
        except Exception:   # noqa: BLE001 - closing anyway
            pass
        finally:
            quiet.setLevel(level)
        if self.cluster is not None:
            try:
                self.cluster.close(timeout=20)
            except Exception:   # noqa: BLE001
                pass
        if self.local_dir is not None:
            shutil.rmtree(self.local_dir, ignore_errors=True)
        if self._reaper is not None:
            try:
                self._reaper.stdin.close()      # the reaper removes nothing more and exits
                self._reaper.wait(timeout=10)
            except Exception:   # noqa: BLE001
                pass


# ---------------------------------------------------------------------------- the study
def run_study(study: Study, out_dir=None, fmu_dir=None, reuse: bool = False, quiet: bool = True,
              algorithm: Optional[str] = None, report: bool = True,
              log: Optional[Callable[[str], None]] = None, scheduler: Optional[str] = None) -> StudyOutcome:
    """Run every planned run of ``study`` on Dask (module docstring) and write the report.

    Study errors (format, missing scenario files, scenario or system errors of any run)
    raise :class:`StudyError` / ``ValueError`` before any run starts."""
    say = log if (log is not None and not quiet) else (lambda m: None)
    t_start = time.perf_counter()
    if algorithm is not None:
        study = select(study, experiment={"algorithm": algorithm})
    if scheduler is not None:
        study = select(study, scheduler=scheduler)
    out = Path(out_dir) if out_dir is not None else Path("results") / study.name
    runs = plan(study)
    names = fmu_names(study, runs)
    from ..locks import FolderLock
    from ..run import check_folder

    created = [p for p in (out, out / "fmus") if not p.exists()]
    lock = FolderLock(out, "study folder").acquire()   # one study or run per folder: else exit 2
    try:
        check_folder(out, "study folder", StudyError)
        return _run_study(study, out, runs, names, created, fmu_dir, reuse, say, t_start, report)
    finally:
        lock.release()


def _run_study(study, out, runs, names, created, fmu_dir, reuse, say, t_start, report) -> StudyOutcome:
    from ..system import build_system

    try:
        fmu_paths = prepare_fmus(names, out, fmu_dir, log=say)
        hashes = {n: fmu_source_hash(p) for n, p in fmu_paths.items()}
        content = {n: fmu_content_hash(p) for n, p in fmu_paths.items()}

        checked = set()
        entries = []                               # (spec, record, task)
        for spec in runs:
            t = make_task(study, spec, fmu_paths, out / "runs" / spec.key)
            scenario = parse_run(spec, t["data"])
            if (spec.controller, spec.case) not in checked:
                build_system(scenario, log=None)   # every scenario checked before any run starts
                checked.add((spec.controller, spec.case))
            entries.append((spec, run_record(spec, scenario, hashes), t))
    except BaseException:
        # A study refused before its first run leaves no folder (or FMU copies) of its own.
        if created:
            shutil.rmtree(created[0], ignore_errors=True)
        raise

    results: Dict[str, Dict[str, Any]] = {}
    todo = []
    for spec, record, t in entries:
        folder = Path(t["out_dir"])
        if reuse and _reusable(folder, record):
            results[spec.key] = {"status": "reused", "message": ""}
        else:
            if folder.exists():
                shutil.rmtree(folder)              # not reusable: the run writes it anew
            todo.append((spec, record, t))
    todo.sort(key=lambda e: -e[2]["cost"])
    executor_info: Dict[str, Any] = {"kind": "external" if study.scheduler else "local",
                                     "scheduler": study.scheduler, "workers": []}

    def manifest_now(running=()) -> Dict[str, Any]:
        return _manifest(study, out, entries, results, time.perf_counter() - t_start, hashes, executor_info, running)

    _write_manifest(out, manifest_now())           # the plan, before anything runs
    progress = Progress(len(entries), {e[0].key: e[2]["cost"] for e in todo}, say)
    for spec, _, _ in entries:
        if results.get(spec.key, {}).get("status") == "reused":
            progress.reused += 1
    say(f"{study.name}: {len(entries)} runs ({progress.reused} reused, {len(todo)} to run)")
    if todo:
        _execute(study, out, todo, content, fmu_paths, results, executor_info, progress, say, manifest_now)

    wall = time.perf_counter() - t_start
    manifest = manifest_now()
    _write_manifest(out, manifest)
    outcome = StudyOutcome(study, out, manifest["runs"], wall, executor=executor_info)
    if report:
        from . import report as report_mod

        outcome.report_files = report_mod.write_report(out)
        say(f"report in {out / 'report.md'}")
    return outcome


def _execute(study, out, todo, content, fmu_paths, results, executor_info, progress, say, manifest_now) -> None:
    from distributed import Event, as_completed

    from .worker import dask_task

    ex = Executor(study.workers, study.scheduler, say)
    running: Dict[str, Any] = {}                    # key -> future
    try:
        executor_info.update(ex.describe())
        say(f"executor: {ex.kind} Dask cluster at {ex.scheduler}, {len(executor_info['workers'])} worker(s)"
            + (f"; dashboard {ex.dashboard}" if ex.dashboard else ""))
        stop_name = f"wave-nmpc-stop-{uuid.uuid4().hex}"
        Event(stop_name, client=ex.client)       # created unset; set by _stop
        ex.stop_names.append(stop_name)
        blobs = {}
        for name, path in fmu_paths.items():
            blobs[f"fmu_{content[name]}"] = ex.client.scatter(Path(path).read_bytes(), broadcast=True, hash=False)
        by_key = {spec.key: (spec, record, t) for spec, record, t in todo}
        attempts: Dict[str, int] = {}

        def submit(key):
            attempts[key] = attempts.get(key, 0) + 1
            spec, record, t = by_key[key]
            fut = ex.client.submit(dask_task, t, content, stop_name, **blobs, pure=False,
                                   key=f"run-{key}-{attempts[key]}-{uuid.uuid4().hex[:8]}",
                                   priority=int(10 * t["cost"]))
            running[key] = fut
            return fut

        pending = as_completed([submit(spec.key) for spec, _, _ in todo])
        threads = ex.nthreads()
        progress.running = min(threads, len(running))
        _write_manifest(out, manifest_now(running))
        for fut in pending:
            key = _key_of(fut.key)
            try:
                r = fut.result()
            except Exception as exc:   # noqa: BLE001 - a lost worker (KilledWorker) or similar
                if scheduler_lost(ex.client, exc):
                    _lost(ex, running, results, executor_info, exc, say)
                    _write_manifest(out, manifest_now())
                    return
                r = {"status": "crashed", "message": f"{type(exc).__name__}: {exc}", "files": {}}
            fut.release()
            running.pop(key, None)
            for note in r.get("warnings") or ():
                say(f"warning: {key}: {note}")
            if r["status"] == "crashed":
                if attempts[key] < 2:
                    say(f"{key}: {r['message']}; retrying once")
                    pending.add(submit(key))
                    continue
                r["status"], r["message"] = "error", f"crashed twice: {r['message']}"
            if r["status"] == "interrupted":
                # Stopped from outside (its worker got SIGTERM): the study stops as on Ctrl-C.
                results[key] = {k: v for k, v in r.items() if k != "files"}
                raise StudyInterrupted("a run was interrupted", r.get("signal"))
            spec, record, t = by_key[key]
            _write_run(Path(t["out_dir"]), record, r.pop("files", {}))
            results[key] = r
            progress.running = min(threads, len(running))
            progress.update(key, r["status"], r.get("wall_s"))
            _write_manifest(out, manifest_now(running))
    except KeyboardInterrupt:
        say(f"stopping: {len(running)} run(s) not finished are cancelled")
        _stop(ex, running, results, say)
        _write_manifest(out, manifest_now())
        raise
    finally:
        ex.close()


def _lost(ex: "Executor", running: Dict[str, Any], results, executor_info, exc: BaseException, say) -> None:
    """The scheduler is gone: every run not finished is "not run" (the runs it took down are
    not failures of theirs; ``--reuse`` runs them), and study.json's ``executor.lost`` says
    what happened."""
    when = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    reason = getattr(exc, "reason", None) or type(exc).__name__
    message = f"the Dask scheduler at {ex.scheduler} was lost ({reason}) at {when}"
    executor_info["lost"] = {"scheduler": ex.scheduler, "time": when, "reason": reason,
                             "runs_not_run": sorted(running)}
    for key in running:
        results[key] = {"status": "not run", "message": f"{message}: not run (--reuse runs it)"}
    running.clear()
    ex.lost = True
    say(f"{message}: {len(executor_info['lost']['runs_not_run'])} run(s) not run; --reuse completes the study")


def _key_of(dask_key: str) -> str:
    # "run-<key>-<attempt>-<nonce>"; the run key itself has no '-'.
    return dask_key.split("-")[1]


def _stop(ex: Executor, running: Dict[str, Any], results, say, grace: float = 20.0) -> None:
    """Stop the study's runs: set the study's Dask event, which every task polls; a task
    not yet started returns "not run" without starting its process, a running one stops its
    process at the next step and returns "interrupted". Waited for as long as they keep
    ending, up to ``grace`` s for each next one (so that the processes end and their scratch
    folders are removed): a task queued on a worker behind a running one returns only after
    that one, and on a loaded machine stopping a run's process takes seconds, so one bound
    for all of them left queued runs "interrupted" and scratch folders behind. The rest is
    cancelled."""
    from distributed import Event, wait

    try:
        for name in ex.stop_names:
            Event(name, client=ex.client).set()
        left = list(running.values())
        while left:
            done, not_done = wait(left, timeout=grace, return_when="FIRST_COMPLETED")
            if not done:
                break
            left = list(not_done)
    except BaseException:   # noqa: BLE001 - a second Ctrl-C, no run ending within grace, a lost scheduler: give up
        pass
    for key, fut in running.items():
        status, message = "interrupted", ""
        try:
            if fut.status == "finished":
                r = fut.result(timeout=1)
                status, message = r.get("status", "interrupted"), r.get("message", "")
        except BaseException:   # noqa: BLE001
            pass
        # A run that happened to finish in the meantime is not kept either (its folder
        # would need writing while the study is being stopped): --reuse runs it again.
        results[key] = ({"status": "not run", "message": ""} if status == "not run" else
                        {"status": "interrupted", "message": "stopped with the study, not kept"
                         + (f" ({message})" if message else "")})
    try:
        ex.client.cancel(list(running.values()), force=True)
    except BaseException:   # noqa: BLE001
        pass


def _write_run(folder: Path, record: Dict[str, Any], files: Dict[str, bytes]) -> None:
    """Write a run's folder whole: into a temporary sibling, then renamed into place."""
    tmp = folder.with_name(f".{folder.name}.partial-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for rel, data in files.items():
        p = tmp / rel
        if ".." in Path(rel).parts or Path(rel).is_absolute():
            raise StudyError(f"a worker returned a file outside the run folder: {rel!r}")
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    (tmp / "run.json").write_text(json.dumps(record, indent=2) + "\n")
    if folder.exists():
        shutil.rmtree(folder)
    os.replace(tmp, folder)


def _write_manifest(out: Path, manifest: Dict[str, Any]) -> None:
    from ..observers import write_atomic

    write_atomic(out / "study.json", json.dumps(manifest, indent=2, default=str) + "\n")


def _manifest(study: Study, out: Path, entries, results, wall: float, hashes, executor, running=()) -> Dict[str, Any]:
    """study.json: the plan and every run's status; a run in progress is "not run" (it is
    not kept if the study stops now)."""
    from ..observers import versions

    runs = []
    for spec, record, t in entries:
        r = results.get(spec.key) or {"status": "not run", "message": ""}
        runs.append({"key": spec.key, "controller": spec.controller, "case": spec.case,
                     "seed_index": spec.seed_index, "sea_seed": spec.sea_seed, "noise_seed": spec.noise_seed,
                     "scenario_file": str(spec.scenario_path),
                     "folder": str(Path("runs") / spec.key), "status": r["status"],
                     "message": r.get("message", ""), "wall_s": r.get("wall_s"),
                     "loop_cpu_s": r.get("loop_cpu_s"), "host": r.get("host"), "traceback": r.get("traceback"),
                     "warnings": r.get("warnings") or []})
    return {
        "name": study.name, "description": study.description,
        "source": str(study.source) if study.source else None,
        "study": study.data.get("study", {}),
        "cases": list(study.cases), "seeds": study.seeds, "wave_seed": study.wave_seed,
        "noise_seed": study.noise_seed, "workers": study.workers, "experiment_overrides": study.experiment,
        "overrides": study.overrides, "physics": study.physics,
        "controllers": {n: {"scenario": c.scenario, "label": c.label, "parameters": c.parameters,
                            "physics": c.physics}
                        for n, c in study.controllers.items()},
        "compare": [asdict(c) for c in study.compare],
        "figures": study.figures,
        "fmu_hashes": hashes,
        "executor": executor,
        "wall_s": wall, "cpu_count": os.cpu_count(),
        "versions": versions(),
        "runs": runs,
    }
