"""Study throughput on Dask: the paper's study (scenarios/paper.toml) with 1 and 2 local
workers, and on an external cluster (`dask scheduler` + two `dask worker` on loopback);
prints each wall time, the 2-worker speed-up and whether the external run's tables equal
the local ones (one run each).

    python benchmarks/bench_study.py --seeds 1 --stop 330
"""
from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--stop", type=float, default=330.0)
    p.add_argument("--controllers", default=None)
    p.add_argument("--skip-external", action="store_true", help="only the local 1- and 2-worker runs")
    a = p.parse_args(argv)
    from orchestrator import study as st

    study = st.select(st.load(ROOT / "scenarios" / "paper.toml"), seeds=a.seeds, experiment={"stop": a.stop},
                      controllers=a.controllers.split(",") if a.controllers else None)
    tmp = Path(tempfile.mkdtemp(prefix="bench_study_"))
    walls = {}
    for n in (1, 2):
        t0 = time.perf_counter()
        o = st.run_study(st.select(study, workers=n), out_dir=tmp / f"local{n}", report=True)
        walls[n] = time.perf_counter() - t0
        print(f"local, {n} worker(s): {len(o.runs)} runs in {walls[n]:.1f} s ({'ok' if o.ok else 'NOT ok'})", flush=True)
    print(f"speed-up 2 vs 1 workers: {walls[1] / walls[2]:.2f}x", flush=True)
    if a.skip_external:
        return 0
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    addr = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env, stderr=subprocess.DEVNULL)]
    try:
        for i in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nthreads", "1",
                                           "--host", "127.0.0.1", "--no-dashboard"], env=env, stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(addr, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        t0 = time.perf_counter()
        o = st.run_study(study, out_dir=tmp / "external", scheduler=addr)
        wall = time.perf_counter() - t0
    finally:
        for pr in procs[::-1]:
            pr.terminate()
            pr.wait(timeout=30)
    same = all((tmp / "local2" / f).read_bytes() == (tmp / "external" / f).read_bytes()
               for f in ("results.csv", "reductions.csv", "loss_of_control.csv"))
    print(f"external scheduler + 2 workers: {len(o.runs)} runs in {wall:.1f} s; tables identical to local: {same}")
    print(f"(folders in {tmp})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
