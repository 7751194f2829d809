"""The study on Dask distributed: a reduced study gives the same tables and time series on
the default local cluster and on an external `dask scheduler` + two `dask worker`
processes on loopback; the faults of issue 12 (SIGKILL, SIGINT, SIGTERM of the client, a
run's process killed, a lost worker) leave a consistent study.json, no process behind, and
``--reuse`` completes the study; the Wilson interval against published values."""
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest

from orchestrator import study as st
from orchestrator.study import statistics

pytestmark = pytest.mark.slow   # Dask clusters and studies

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
MARK = "WAVE_NMPC_TEST_MARK"


def study_file(folder: Path, stop: float, seeds: int = 2, cases=("W1",), controllers=("cpd", "ff")) -> Path:
    lines = ['name = "dask_reduced"', "[study]", "cases = [" + ", ".join(f'"{c}"' for c in cases) + "]",
             f"seeds = {seeds}", "workers = 2", "[study.controllers]"]
    lines += [f'{c} = "{SCENARIOS}/{c}_{{case}}.toml"' for c in controllers]
    lines += ["[study.experiment]", f"stop = {stop}", "warmup = 2.0"]
    path = folder / "s.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def marked_pids(mark: str):
    """Processes (of any parent) whose environment carries ``MARK=mark``."""
    needle = f"{MARK}={mark}".encode()
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == os.getpid():
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as f:
                if needle in f.read().split(b"\0"):
                    out.append(int(d))
        except OSError:
            continue
    return out


def wait_until(cond, timeout=60.0, poll=0.2):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(poll)
    return cond()


def start_study(path: Path, out: Path, fmu_dir: Path, mark: str, tmp: Path, *extra):
    env = dict(os.environ, **{MARK: mark}, TMPDIR=str(tmp), PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "orchestrator.study", str(path), "--out", str(out),
                             "--fmu-dir", str(fmu_dir), *extra], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)


def statuses(out: Path):
    return {r["key"]: r["status"] for r in json.loads((out / "study.json").read_text())["runs"]}


def run_children(mark: str):
    """The runs' own processes (python -m orchestrator.study.worker) of the marked study."""
    pids = []
    for pid in marked_pids(mark):
        try:
            if b"orchestrator.study.worker" in Path(f"/proc/{pid}/cmdline").read_bytes():
                pids.append(pid)
        except OSError:
            pass
    return pids


@pytest.fixture
def scratch():
    # A private TMPDIR: extraction and scratch folders left behind are seen here only.
    d = Path(tempfile.mkdtemp(prefix="dask_test_"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


def leftovers(tmp: Path):
    return sorted(p.name for p in tmp.iterdir() if p.name.startswith(("wave_nmpc_run_", "wave_nmpc_fmus_", "wave_nmpc_dask_")))


# ---------------------------------------------------------------------------- Wilson
@pytest.mark.parametrize("k, n, low, high", [
    # Newcombe, "Two-sided confidence intervals for the single proportion", Stat. Med. 17
    # (1998), Table I, method 3 (Wilson score, no continuity correction).
    (81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718)])
def test_wilson_matches_published_intervals(k, n, low, high):
    r = statistics.wilson(k, n)
    assert r.rate == pytest.approx(k / n)
    assert r.low == pytest.approx(low, abs=6e-5) and r.high == pytest.approx(high, abs=6e-5)


def test_wilson_limits_and_errors():
    z2 = 1.959963984540054 ** 2
    for n in (1, 30, 270):      # k = 0: the upper end is z^2 / (n + z^2); k = n mirrors it
        assert statistics.wilson(0, n).high == pytest.approx(z2 / (n + z2))
        assert statistics.wilson(n, n).low == pytest.approx(n / (n + z2))
    assert math.isnan(statistics.wilson(0, 0).rate)
    with pytest.raises(ValueError, match="0 <= k <= n"):
        statistics.wilson(3, 2)


# ---------------------------------------------------------------------------- local vs external
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_local_and_external_cluster_give_identical_tables(tmp_path, study_fmu_dir):
    path = study_file(tmp_path, stop=6.0)
    local = st.run_study(st.load(path), out_dir=tmp_path / "local", fmu_dir=study_fmu_dir)
    assert local.ok and local.executor["kind"] == "local" and len(local.executor["workers"]) == 2
    assert all(w["host"] == "127.0.0.1" and w["nthreads"] == 1 for w in local.executor["workers"])

    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for i in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr,
                                           "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard",
                                           "--name", f"w{i}"], env=env, cwd=tmp_path,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(addr, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        ext = st.run_study(st.load(path), out_dir=tmp_path / "external", fmu_dir=study_fmu_dir, scheduler=addr)
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
    assert ext.ok and ext.executor["kind"] == "external" and ext.executor["scheduler"] == addr
    assert sorted(w["name"] for w in ext.executor["workers"]) == ["w0", "w1"]
    for name in ("results.csv", "reductions.csv", "loss_of_control.csv"):
        assert (tmp_path / "local" / name).read_bytes() == (tmp_path / "external" / name).read_bytes(), name
    for r in local.runs:
        a = (tmp_path / "local" / r["folder"] / "timeseries.csv").read_bytes()
        assert a == (tmp_path / "external" / r["folder"] / "timeseries.csv").read_bytes(), r["key"]
    # And a study's run is the same scenario run on its own (python -m orchestrator run),
    # byte for byte: the Dask workers' thread limits do not reach the runs.
    folder = tmp_path / "local" / "runs" / "ff_W1_seed1"
    scen = json.loads((folder / "run.json").read_text())["scenario"]
    code = ("import json, sys; from pathlib import Path; from orchestrator import scenario as sc; "
            "from orchestrator.run import run; d = json.load(open(sys.argv[1])); "
            "run(sc.parse(d, base_dir=Path(sys.argv[3])), out_dir=sys.argv[2], quiet=True, figures=False, log=None)")
    (tmp_path / "scen.json").write_text(json.dumps(scen))
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "scen.json"), str(tmp_path / "solo"),
                    str(SCENARIOS)], check=True, env=env, cwd=ROOT, timeout=300)
    assert (tmp_path / "solo" / "timeseries.csv").read_bytes() == (folder / "timeseries.csv").read_bytes()


# ---------------------------------------------------------------------------- faults
def test_sigkill_of_the_client_leaves_a_manifest_and_no_process(tmp_path, study_fmu_dir, scratch):
    mark = uuid.uuid4().hex
    path = study_file(tmp_path, stop=120.0, seeds=3)
    proc = start_study(path, tmp_path / "out", study_fmu_dir, mark, scratch)
    try:
        assert wait_until(lambda: len(run_children(mark)) >= 1, timeout=90), "no run started"
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert wait_until(lambda: not marked_pids(mark), timeout=30), f"survivors: {marked_pids(mark)}"
    s = statuses(tmp_path / "out")
    assert len(s) == 6 and set(s.values()) <= {"ok", "not run"}
    # --reuse completes the study (and removes the scratch folders of the killed workers).
    proc = start_study(path, tmp_path / "out", study_fmu_dir, mark, scratch, "--reuse", "--stop", "6")
    proc.communicate(timeout=300)
    assert proc.returncode == 0
    assert set(statuses(tmp_path / "out").values()) <= {"ok", "reused"}
    assert not leftovers(scratch) and not marked_pids(mark)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_at_once_and_keeps_finished_runs(tmp_path, study_fmu_dir, scratch, sig):
    mark = uuid.uuid4().hex
    path = study_file(tmp_path, stop=6.0, seeds=2)
    out = tmp_path / "out"
    # A first short study: every run ok; then the same study with longer missions, which
    # replans every run, stopped once runs are in progress.
    first = st.run_study(st.load(path), out_dir=out, fmu_dir=study_fmu_dir, report=False)
    assert first.ok
    long = study_file(tmp_path, stop=200.0, seeds=4)
    proc = start_study(long, out, study_fmu_dir, mark, scratch)
    assert wait_until(lambda: len(run_children(mark)) >= 2, timeout=90), "runs did not start"
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err.decode()[-2000:]
    assert wait_until(lambda: not marked_pids(mark), timeout=30), f"survivors: {marked_pids(mark)}"
    assert wait_until(lambda: not leftovers(scratch), timeout=60), leftovers(scratch)
    s = statuses(out)
    # 200 s missions cannot have finished: the running ones are "interrupted", the queued
    # ones were cancelled before they started ("not run"), none is mislabelled.
    assert len(s) == 8 and "interrupted" in s.values() and "not run" in s.values()
    assert set(s.values()) <= {"interrupted", "not run"}
    for key, status in s.items():
        assert not (out / "runs" / key).exists(), key    # nothing half-written is kept


def _a_study_with_a_run_in_progress(tmp_path, study_fmu_dir, scratch):
    """A 2-seed study started as a client process, once one of its runs is going: (the
    client, its output folder, the mark of its processes, the pid of that run)."""
    mark = uuid.uuid4().hex
    path = study_file(tmp_path, stop=40.0, seeds=2)
    out = tmp_path / "out"
    proc = start_study(path, out, study_fmu_dir, mark, scratch)
    assert wait_until(lambda: len(run_children(mark)) >= 1, timeout=90)
    return proc, out, mark, run_children(mark)[0]


def test_a_killed_run_process_is_retried_once(tmp_path, study_fmu_dir, scratch):
    proc, out, mark, victim = _a_study_with_a_run_in_progress(tmp_path, study_fmu_dir, scratch)
    os.kill(victim, signal.SIGKILL)      # the run's process dies without a result
    _, err = proc.communicate(timeout=300)
    text = err.decode()
    assert proc.returncode == 0, text[-2000:]
    assert "retrying once" in text
    assert set(statuses(out).values()) == {"ok"}
    assert not marked_pids(mark)


def test_a_lost_worker_costs_only_a_rerun_of_its_run(tmp_path, study_fmu_dir, scratch):
    proc, out, mark, child = _a_study_with_a_run_in_progress(tmp_path, study_fmu_dir, scratch)
    worker = int(Path(f"/proc/{child}/stat").read_text().rsplit(")", 1)[1].split()[1])   # its parent
    assert b"spawn_main" in Path(f"/proc/{worker}/cmdline").read_bytes()           # a Dask worker process
    os.kill(worker, signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err.decode()[-2000:]
    assert set(statuses(out).values()) == {"ok"}
    assert wait_until(lambda: not marked_pids(mark), timeout=30), marked_pids(mark)


def test_the_local_cluster_listens_on_loopback_only():
    import psutil

    from orchestrator.study.execution import Executor

    ex = Executor(2)
    try:
        me = psutil.Process()
        procs = [me] + me.children(recursive=True)
        listening = [c.laddr for p in procs for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
        assert listening and all(a.ip == "127.0.0.1" for a in listening), listening
        assert all(w["nthreads"] == 1 for w in ex.describe()["workers"]) and len(ex.describe()["workers"]) == 2
    finally:
        ex.close()


def test_progress_counts_reused_runs_within_the_total():
    from orchestrator.study.execution import Progress

    lines = []
    p = Progress(total=6, costs={"a": 1.0, "b": 3.0, "c": 1.0}, say=lines.append)
    p.reused = 3                         # 3 of 6 reused; 3 to run
    for key, status in (("a", "ok"), ("b", "failed"), ("c", "ok")):
        p.update(key, status, 1.0)
    assert [ln.split("]")[1].split(" runs")[0].strip() for ln in lines] == ["4/6", "5/6", "6/6"]
    assert "(2 ok, 1 failed, 3 reused, 0 running)" in lines[-1]
    assert "~0 s left" in lines[-1]


def test_thirty_seeds_per_cell(tmp_path, study_fmu_dir):
    """M = 30 (the issue's 270-run study in miniature: one cell): every run ok, each metric
    with n = 30 and the Student t interval of the 30 values in runs.csv (scipy), the
    loss-of-control rate with its Wilson interval."""
    import csv

    import numpy as np
    from scipy import stats

    path = study_file(tmp_path, stop=2.8, seeds=30, controllers=("cpd",))   # a 0.8 s mission (4 dt multiples)
    o = st.run_study(st.load(path), out_dir=tmp_path / "out", fmu_dir=study_fmu_dir)
    assert o.ok and len(o.runs) == 30
    with open(tmp_path / "out" / "runs.csv") as f:
        x = np.array([float(r["surge_rmse"]) for r in csv.DictReader(f)])
    with open(tmp_path / "out" / "results.csv") as f:
        row = next(r for r in csv.DictReader(f) if r["metric"] == "surge_rmse")
    assert int(row["n"]) == 30
    half = stats.t.ppf(0.975, 29) * x.std(ddof=1) / math.sqrt(30)
    assert float(row["mean"]) == pytest.approx(x.mean(), rel=1e-12)
    assert float(row["ci95_half"]) == pytest.approx(half, rel=1e-9)
    with open(tmp_path / "out" / "loss_of_control.csv") as f:
        lc = list(csv.DictReader(f))
    assert len(lc) == 1 and int(lc[0]["n"]) == 30
    k = int(lc[0]["lost"])
    w = statistics.wilson(k, 30)
    assert float(lc[0]["wilson95_high"]) == pytest.approx(w.high)


def test_an_unreachable_scheduler_and_a_bad_address_are_named_errors(tmp_path, study_fmu_dir):
    path = study_file(tmp_path, stop=6.0)
    port = _free_port()                  # nothing listens there
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "orchestrator.study", str(path), "--out", str(tmp_path / "o"),
                           "--fmu-dir", str(study_fmu_dir), "--scheduler", f"tcp://127.0.0.1:{port}"],
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert f"cannot reach the Dask scheduler 'tcp://127.0.0.1:{port}'" in proc.stderr
    path.write_text(path.read_text().replace("workers = 2", "workers = 2\nscheduler = 8786"))
    with pytest.raises(st.StudyError, match="study.scheduler must be a Dask scheduler address"):
        st.load(path)


def test_the_dashboard_link_is_shown_only_when_it_answers():
    """A scheduler without a dashboard still serves HTTP on its port (404 on /status): the
    study prints the link only when a GET succeeds."""
    import http.server
    import threading
    from orchestrator.study import execution

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            self.send_response(200 if self.path == "/status" else 404)
            self.end_headers()

        def log_message(self, *args):
            pass

    server = http.server.HTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        base = f"http://127.0.0.1:{server.server_port}"
        assert execution._answers(base + "/status")
        assert not execution._answers(base + "/none")
    finally:
        server.shutdown()
        server.server_close()
    assert not execution._answers(base + "/status", timeout=0.5)   # nothing listens any more


def test_a_study_refused_before_its_first_run_leaves_no_folder_behind(tmp_path, study_fmu_dir):
    """A mission the Reference FMU cannot fly (--set mission.leg_duration=0.25: 2.5 steps, its
    corners off the sample grid) is refused before any run: no study folder and no FMU copies
    are left; in a folder that held files already, only what the refused study added goes."""
    path = study_file(tmp_path, stop=2.9, seeds=1, controllers=("cpd",))
    study = st.select(st.load(path), overrides=["mission.leg_duration=0.25"])
    out = tmp_path / "new"
    with pytest.raises(ValueError, match="mission.leg_duration = 0.25 s is not a whole number of steps"):
        st.run_study(study, out_dir=out, fmu_dir=study_fmu_dir)
    assert not out.exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="mission.leg_duration = 0.25 s is not a whole number of steps"):
        st.run_study(study, out_dir=kept, fmu_dir=study_fmu_dir)
    assert sorted(p.name for p in kept.iterdir()) == ["notes.txt"]
