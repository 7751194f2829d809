"""What a long-lived study worker survives: many short runs in one process (as an in-worker
Dask task would make them), with the process's resident memory, open file descriptors,
mapped FMU libraries and failures printed every ``--every`` runs (one series).

    python benchmarks/worker_soak.py --runs 200 --stop 2.0 [--controllers cpd,ff,nmpc]

Each run is a study run (orchestrator.study.planning): the controller's W1 scenario with
seed i, a ``stop`` s mission without warm-up, written to a temporary folder."""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def mapped_fmu_libs() -> int:
    with open("/proc/self/maps") as f:
        return len({line.split()[-1] for line in f if line.rstrip().endswith(".so") and "wave_nmpc_fmus_" in line})


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--stop", type=float, default=2.0)
    p.add_argument("--every", type=int, default=20)
    p.add_argument("--controllers", default="cpd,ff")
    a = p.parse_args(argv)
    from orchestrator.study import planning as sp
    from orchestrator.study import worker

    text = ('[study]\ncases = ["W1"]\nseeds = 1\n[study.controllers]\n'
            + "".join(f'{c} = "{ROOT}/scenarios/{c}_{{case}}.toml"\n' for c in a.controllers.split(","))
            + f"[study.experiment]\nstop = {a.stop}\nwarmup = 0.0\n")
    tmp = Path(tempfile.mkdtemp(prefix="worker_soak_"))
    try:
        (tmp / "s.toml").write_text(text)
        study = sp.select(sp.load(tmp / "s.toml"), seeds=a.runs)
        runs = sp.plan(study)
        fmu_paths = sp.prepare_fmus(sp.fmu_names(study, runs), tmp, None)
        bad = 0
        t0 = time.perf_counter()
        print(f"{'runs':>5} {'rss MB':>8} {'maxrss MB':>9} {'fds':>4} {'FMU libs':>8} {'failed':>6} {'s/run':>6}")
        for i in range(a.runs):
            spec = runs[(i % len(study.controllers)) * a.runs + i // len(study.controllers)]
            task = sp.task(study, spec, fmu_paths, tmp / "out")
            r = worker.run_in_process(task)
            bad += r["status"] != "ok"
            shutil.rmtree(tmp / "out", ignore_errors=True)
            if (i + 1) % a.every == 0 or i == 0:
                print(f"{i + 1:5d} {rss_mb():8.1f} {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:9.1f} "
                      f"{fds():4d} {mapped_fmu_libs():8d} {bad:6d} {(time.perf_counter() - t0) / (i + 1):6.2f}",
                      flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
