"""Exit soak (not a test): do hosts that load the FMUs leave cleanly, every time?

Two kinds of process, each started many times, two at a time:

* the plain C host (``tests/hosts/fmi2_host.c``) on the C-PD loop of ``scenarios/cpd_W1.toml``
  (``--stop`` s): five FMUs, one library copy each, FMI 2.0 calls only, then ``main`` returns;
* a Python process that loads all eight FMUs through FMPy, each from its own extracted
  library (eight copies of the pythonfmu wrapper in one process): instantiate, initialise
  with the default parameters, a few steps, terminate, free, and a normal interpreter exit
  (no ``os._exit``, no library-specific clean-up call).

Prints, per kind, how many runs exited with code 0 and the distinct failure codes (a negative
code is the signal, e.g. -11 SIGSEGV, -6 SIGABRT) with their counts and the last lines of one
failure's stderr.

    python benchmarks/exit_soak.py [--host-runs 50] [--fmpy-runs 200] [--jobs 2] [--stop 2]
"""
from __future__ import annotations

import argparse
import collections
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FMUS = ("WaveField", "Vehicle", "EKF", "Reference", "CPD", "FF", "DSWP", "NMPC")

CHILD = r'''
import sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

fmus = []
for d in sys.argv[1:]:
    md = read_model_description(d + "/modelDescription.xml")
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=md.coSimulation.modelIdentifier)
    fmus.append(fmu)
for fmu in fmus:
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
for k in range(3):
    for fmu in fmus:
        fmu.doStep(currentCommunicationPoint=0.1 * k, communicationStepSize=0.1)
for fmu in fmus:
    fmu.terminate()
    fmu.freeInstance()
print("done", len(fmus))
'''


def soak(label, command, runs, jobs, done, env=None, timeout=300.0):
    """Run ``command(i)`` ``runs`` times; a run counts as exiting 0 only if its output also
    holds ``done`` (it did its work)."""
    def one(i):
        try:
            p = subprocess.run(command(i), capture_output=True, text=True, env=env, timeout=timeout)
            if p.returncode == 0 and done not in p.stdout + p.stderr:
                return "0 without finishing", p.stderr
            return p.returncode, p.stderr
        except subprocess.TimeoutExpired as exc:
            return "timeout", str(exc)

    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        results = list(pool.map(one, range(runs)))
    wall = time.perf_counter() - t0
    codes = collections.Counter(code for code, _ in results)
    ok = codes.pop(0, 0)
    failures = ", ".join(f"{c}: {n}" for c, n in sorted(codes.items(), key=str)) or "none"
    print(f"{label}: {ok} of {runs} exited 0; failure codes {failures}   ({wall:.0f} s, {jobs} at a time)")
    bad = next((err for code, err in results if code != 0), None)
    if bad:
        print("  one failure's stderr, last lines:")
        for line in bad.strip().splitlines()[-6:]:
            print("   ", line)
    return ok, codes


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--host-runs", type=int, default=50)
    p.add_argument("--fmpy-runs", type=int, default=200)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--stop", type=float, default=2.0, help="simulated time of a C host run (s)")
    p.add_argument("--fmu-dir", type=Path, default=None)
    args = p.parse_args(argv)

    sys.path.insert(0, str(ROOT))
    from components.fmi import build
    from fmpy import extract
    from tests.hosts import wiring as w

    failed = 0
    with tempfile.TemporaryDirectory(prefix="exit_soak_") as tmp:
        tmp = Path(tmp)
        if args.host_runs:
            if w.compiler() is None:
                print("C host: skipped, no C compiler (cc)")
            else:
                exe = w.compile_host(tmp)
                system = w.system_of(w.shortened(ROOT / "scenarios" / "cpd_W1.toml", args.stop),
                                     fmu_dir=args.fmu_dir)
                wiring = w.write_wiring(system, tmp / "host")
                ok, _ = soak(f"C host, C-PD loop ({args.stop:g} s, 5 FMUs)",
                             lambda i: [str(exe), str(wiring), str(tmp / "host" / f"out{i}.csv")],
                             args.host_runs, args.jobs, "steps of 5 instances done", env=w.host_env())
                failed += args.host_runs - ok
        if args.fmpy_runs:
            built = build.ensure_built(FMUS, args.fmu_dir, log=None)
            dirs = [extract(str(built[name]), unzipdir=str(tmp / "fmpy" / name)) for name in FMUS]
            ok, _ = soak("FMPy, 8 FMUs as 8 library copies, normal exit",
                         lambda i: [sys.executable, "-c", CHILD] + dirs, args.fmpy_runs, args.jobs,
                         f"done {len(FMUS)}")
            failed += args.fmpy_runs - ok
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
