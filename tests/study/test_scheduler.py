"""The study's Dask client against what answers at ``--scheduler`` (docs/reliability.md,
"Security"): an HTTP server, a server that sends something else, a malformed address, a
scheduler killed mid-study; and the local cluster's scratch folder after a SIGKILL."""
import json
import os
import signal
import socket
import socketserver
import subprocess
import sys
import threading
import uuid
from pathlib import Path

import pytest

from orchestrator import study as st
from orchestrator.study import execution

from .test_dask import ROOT, _free_port, marked_pids, run_children, start_study, statuses, study_file, wait_until


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True


def serve(greeting=None):
    """A TCP server on loopback that sends ``greeting`` on each connection (None: nothing,
    as an HTTP server waiting for its request) and keeps it open; (address, server)."""
    class Handler(socketserver.BaseRequestHandler):
        def handle(self):
            if greeting is not None:
                self.request.sendall(greeting)
            self.request.settimeout(30)
            try:
                self.request.recv(1 << 16)
            except OSError:
                pass

    server = _Server(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return f"tcp://127.0.0.1:{server.server_address[1]}", server


@pytest.fixture
def quick(monkeypatch):
    monkeypatch.setattr(execution, "CONNECT_TIMEOUT", 1.0)


@pytest.mark.parametrize("greeting, message", [
    (None, "it sent nothing within 1 s of the connection (a scheduler sends its handshake at once; is it an "
           "HTTP server, or the dashboard's port?)"),
    (b"SSH-2.0-OpenSSH_9.6\r\n", "it answered b'SSH-2.0-OpenSSH_9.6\\r\\n'"),
    # eight bytes read as a frame length of 3.07 EiB: Dask tried to allocate it
    (b"\xff" * 7 + b"\x2a" + b"junk", "it answered b'\\xff\\xff\\xff\\xff\\xff\\xff\\xff*junk'"),
])
def test_a_server_that_is_not_a_dask_scheduler_is_a_named_error(tmp_path, quick, greeting, message):
    address, server = serve(greeting)
    try:
        with pytest.raises(st.StudyError) as info:
            execution.Executor(1, address)
        assert str(info.value) == f"{address!r} is not a Dask scheduler: {message}"
    finally:
        server.shutdown()
        server.server_close()


def test_an_http_server_as_the_scheduler_exits_2_with_every_run_not_run(tmp_path, study_fmu_dir, quick, capsys):
    """The issue's case end to end, a real HTTP server (the study used to wait for ever)."""
    import http.server

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        path = study_file(tmp_path, stop=6.0)
        code = st.cli_run(path, out=tmp_path / "out", fmu_dir=study_fmu_dir, quiet=True,
                          scheduler=f"127.0.0.1:{server.server_port}")
    finally:
        server.shutdown()
        server.server_close()
    assert code == 2
    err = capsys.readouterr().err
    assert f"error: '127.0.0.1:{server.server_port}' is not a Dask scheduler: it sent nothing within 1 s" in err
    assert {r["status"] for r in json.loads((tmp_path / "out" / "study.json").read_text())["runs"]} == {"not run"}


@pytest.mark.parametrize("address, why", [("notaurl:xyz", "the port 'xyz' is not a number in 1..65535"),
                                          ("tcp://10.0.0.5", "no HOST:PORT")])
def test_a_malformed_scheduler_address_is_a_named_error(tmp_path, address, why):
    path = study_file(tmp_path, stop=6.0)
    with pytest.raises(st.StudyError, match=rf"scheduler must be a Dask scheduler address such as .*, got "
                                            rf"'{address}' \({why}\)"):
        st.select(st.load(path), scheduler=address)


@pytest.mark.slow
def test_a_scheduler_lost_mid_study_is_named_and_its_runs_are_not_run(tmp_path, study_fmu_dir):
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                  "--port", str(port), "--dashboard-address", "127.0.0.1:0"], env=env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wtmp = tmp_path / "worker-tmp"
    wtmp.mkdir()
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nthreads", "1",
                               "--host", "127.0.0.1", "--no-dashboard"], env={**env, "TMPDIR": str(wtmp)},
                              cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    out = tmp_path / "out"
    try:
        from distributed import Client

        with Client(addr, timeout="30s") as c:
            c.wait_for_workers(1, timeout=60)
        mark = uuid.uuid4().hex
        path = study_file(tmp_path, stop=200.0, seeds=2)
        proc = start_study(path, out, study_fmu_dir, mark, tmp_path, "--scheduler", addr)
        # the runs' processes are the external worker's children, not marked: wait for a row
        assert wait_until(lambda: any(wtmp.glob("wave_nmpc_run_*/run/timeseries.partial.csv")), timeout=120)
        scheduler.kill()
        scheduler.wait()
        _, err = proc.communicate(timeout=120)
    finally:
        for p in (worker, scheduler):
            if p.poll() is None:
                p.terminate()
            p.wait(timeout=60)
    text = err.decode()
    assert proc.returncode == 1, text[-2000:]
    assert f"the Dask scheduler at {addr} was lost (scheduler-connection-lost)" in text
    assert "Traceback" not in text
    manifest = json.loads((out / "study.json").read_text())
    lost = manifest["executor"]["lost"]
    assert lost["scheduler"] == addr and lost["reason"] == "scheduler-connection-lost"
    assert {r["status"] for r in manifest["runs"]} == {"not run"}
    assert all("was lost" in r["message"] for r in manifest["runs"])
    assert f"**The Dask scheduler at {addr} was lost at " in (out / "report.md").read_text()


@pytest.mark.slow
def test_the_local_clusters_folder_is_removed_after_a_sigkill_of_the_client(tmp_path, study_fmu_dir):
    """Dask's workers' folder (wave_nmpc_dask_<pid>_*) is removed by the client's reaper
    process once the client is dead: a SIGKILL used to leave it in TMPDIR for ever."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    mark = uuid.uuid4().hex
    path = study_file(tmp_path, stop=120.0, seeds=1, controllers=("cpd",))
    proc = start_study(path, tmp_path / "out", study_fmu_dir, mark, tmp)
    try:
        assert wait_until(lambda: len(run_children(mark)) >= 1, timeout=120), "no run started"
        assert list(tmp.glob(f"wave_nmpc_dask_{proc.pid}_*"))
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert wait_until(lambda: not marked_pids(mark), timeout=60), f"survivors: {marked_pids(mark)}"
    assert wait_until(lambda: not list(tmp.iterdir()), timeout=60), sorted(p.name for p in tmp.iterdir())
