"""Run a checked :class:`~orchestrator.system.System` in hosts other than the project's master:
the plain C host ``fmi2_host.c`` beside this file (its wiring file, compiling, running), and the
project's master itself as the reference the other hosts are compared with.

Command line (writes the wiring file and the unzipped FMUs, prints how to build and run)::

    python -m tests.hosts.wiring scenarios/cpd_W1.toml OUT_DIR [--stop 20] [--algorithm jacobi]
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple
from urllib.parse import quote

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
HOST_SOURCE = Path(__file__).resolve().parent / "fmi2_host.c"

from orchestrator import scenario as sc  # noqa: E402
from orchestrator.master import Master, RunResult  # noqa: E402
from orchestrator.observers import Series  # noqa: E402
from orchestrator.system import System, build_system  # noqa: E402

TYPES = {"Real": "real", "Integer": "integer", "Enumeration": "integer", "Boolean": "boolean",
         "String": "string"}


# ---------------------------------------------------------------------------- scenarios
def shortened(path, stop: float, warmup: Optional[float] = None,
              parameters: Optional[Dict[str, Dict[str, object]]] = None) -> sc.Scenario:
    """The scenario file ``path`` with ``experiment.stop = stop`` and the warm-up moved to
    ``warmup`` (default: the file's if it is before ``stop``, else about half the run, so that
    the mission lasts a whole number of 4 steps as the Reference FMU requires);
    ``parameters`` (instance -> FMI parameter name -> value) added to the instances' own."""
    path = Path(path)
    data = sc.read_toml(path)
    for name, values in (parameters or {}).items():
        fmu = dict(data["fmus"][name])
        fmu["parameters"] = {**fmu.get("parameters", {}), **values}
        data["fmus"] = {**data["fmus"], name: fmu}
    exp = dict(data.get("experiment", {}))
    exp["stop"] = float(stop)
    if warmup is None:
        start = float(exp.get("start", 0.0))
        warmup = float(exp.get("warmup", start))
        if warmup >= stop:
            quarter = 4 * float(exp.get("step", sc.DEFAULT_STEP))
            warmup = round(stop - quarter * max(1, int((stop - start) / 2 / quarter)), 9)
    exp["warmup"] = float(warmup)
    data["experiment"] = exp
    return sc.parse(data, default_name=path.stem, base_dir=path.parent, source=path)


def system_of(scenario: sc.Scenario, fmu_dir=None) -> System:
    return build_system(scenario, fmu_dir=fmu_dir, log=None)


# ---------------------------------------------------------------------------- the reference
def master_series(system: System, algorithm: str = "gauss-seidel") -> Tuple[np.ndarray, np.ndarray, RunResult]:
    """The project's master on ``system``: times (n + 1), the ``system.record`` values
    (n + 1 rows), and the run result."""
    series = Series(system.record)
    result = Master(system, algorithm).run([series])
    return series.times[:series.rows].copy(), series.data[:series.rows].copy(), result


# ---------------------------------------------------------------------------- the C host
def _token(value) -> str:
    return quote(str(value), safe="") or "%00"


def _vr(v) -> str:
    """A value reference as the wiring file gives it: a Real's plain, an Integer's prefixed i,
    a Boolean's b (fmi2_host.c)."""
    return {"Integer": "i", "Boolean": "b"}.get(v.type, "") + str(v.vr)


def unzip_fmus(system: System, dest) -> Dict[str, Path]:
    """Each instance's FMU extracted into ``dest/<instance>`` (one library copy per instance)."""
    from fmpy import extract

    out = {}
    for name, inst in system.instances.items():
        target = Path(dest) / name
        if target.exists():
            shutil.rmtree(target)
        out[name] = Path(extract(str(inst.path), unzipdir=str(target))).resolve()
    return out


def wiring_text(system: System, dirs: Dict[str, Path], algorithm: str = "gauss-seidel", peek: bool = False) -> str:
    """The C host's wiring file (format in ``fmi2_host.c``) for ``system``: the master's
    schedule for ``algorithm``, the instances in the master's order; with ``peek`` the host
    also reads every output it exchanges at the start of each communication point, before
    setting any input (as OMSimulator does), and drops those values.

    The one exchange in Initialization Mode always follows the Gauss-Seidel schedule, so that
    every input holds its source's initial value when the FMUs leave Initialization Mode, as
    libcosim and the project's master (in both modes) start."""
    exp = system.scenario.experiment
    schedule = system.schedule(algorithm)
    init_schedule = system.schedule("gauss-seidel") if algorithm != "gauss-seidel" else None
    order = list(schedule.order)
    index = {n: i for i, n in enumerate(order)}
    lines = ["fmi2_host_wiring 1",
             f"experiment {exp.start!r} {exp.stop!r} {exp.step!r} {exp.n_steps}"]
    for name in order:
        inst = system.instances[name]
        md = inst.model_description
        lines.append(" ".join(["instance", _token(name), _token(inst.model_identifier), _token(md.guid),
                               _token(Path(dirs[name]).resolve())]))
    for name in order:
        inst = system.instances[name]
        for pname, value in inst.parameters.items():
            var = inst.variables[pname]
            kind = TYPES[var.type]
            if kind == "real":
                text = repr(float(value))
            elif kind == "boolean":
                text = "1" if value else "0"
            elif kind == "integer":
                text = str(int(value))
            else:
                text = _token(value)
            lines.append(f"parameter {index[name]} {kind} {var.vr} {text}")
    for link in system.links:
        lines.append(f"connection {index[link.source.instance]} {_vr(link.source)} "
                     f"{index[link.target.instance]} {_vr(link.target)}")
    for visit in schedule.visits:
        ins = [_vr(v) for v in visit.inputs]
        outs = [_vr(v) for v in visit.outputs]
        lines.append(" ".join([f"visit {index[visit.instance]}", str(len(ins))] + ins + [str(len(outs))] + outs))
    for name in order:
        late = schedule.late.get(name, ())
        if late:
            lines.append(" ".join([f"late {index[name]}", str(len(late))] + [_vr(v) for v in late]))
    if init_schedule is not None:
        for visit in init_schedule.visits:
            ins = [_vr(v) for v in visit.inputs]
            outs = [_vr(v) for v in visit.outputs]
            lines.append(" ".join([f"init_visit {index[visit.instance]}", str(len(ins))] + ins
                                  + [str(len(outs))] + outs))
        for name in order:
            late = init_schedule.late.get(name, ())
            if late:
                lines.append(" ".join([f"init_late {index[name]}", str(len(late))] + [_vr(v) for v in late]))
    for v in system.record:
        lines.append(f"record {index[v.instance]} {_vr(v)} {_token(v.full)}")
    if peek:
        for name in order:
            outs = [_vr(v) for visit in schedule.visits if visit.instance == name for v in visit.outputs]
            if outs:
                lines.append(" ".join([f"peek {index[name]}", str(len(outs))] + outs))
    return "\n".join(lines) + "\n"


def write_wiring(system: System, dest, algorithm: str = "gauss-seidel", peek: bool = False) -> Path:
    """``dest/wiring.txt`` (:func:`wiring_text`) and the unzipped FMUs under ``dest/fmus/``."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    dirs = unzip_fmus(system, dest / "fmus")
    path = dest / "wiring.txt"
    path.write_text(wiring_text(system, dirs, algorithm, peek))
    return path


def fmi_headers() -> Path:
    """FMPy's copy of the FMI 2.0 headers (``fmpy/c-code``)."""
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def compiler() -> Optional[str]:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("cc")


def host_or_skip(dest) -> Path:
    """The C host compiled into ``dest`` for a test, which is skipped (saying what is missing)
    without a C compiler or a shared libpython."""
    import pytest

    if compiler() is None:
        pytest.skip("no C compiler: neither $CC nor cc is on PATH")
    try:
        libpython()
    except FileNotFoundError as exc:
        pytest.skip(str(exc))
    return compile_host(dest)


def compile_host(dest, cc: Optional[str] = None) -> Path:
    """Compile ``fmi2_host.c`` into ``dest/fmi2_host``."""
    cc = cc or compiler()
    if cc is None:
        raise FileNotFoundError("no C compiler (cc)")
    exe = Path(dest) / "fmi2_host"
    cmd = [cc, "-O2", "-Wall", "-Wextra", f"-I{fmi_headers()}", str(HOST_SOURCE), "-o", str(exe), "-ldl"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr}")
    return exe


def libpython() -> Path:
    """The shared libpython of this interpreter (to LD_PRELOAD into a C host)."""
    lib = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    if not lib.is_file() or ".so" not in lib.name:
        raise FileNotFoundError(f"no shared libpython at {lib} (Python built without --enable-shared)")
    return lib


def python_path() -> str:
    """The folders holding numpy, scipy and casadi (the FMUs' requirements)."""
    import casadi
    import numpy
    import scipy

    dirs = []
    for mod in (numpy, scipy, casadi):
        d = str(Path(mod.__file__).resolve().parents[1])
        if d not in dirs:
            dirs.append(d)
    return os.pathsep.join(dirs)


def host_env() -> Dict[str, str]:
    env = dict(os.environ)
    env["LD_PRELOAD"] = str(libpython())
    env["PYTHONPATH"] = python_path()
    return env


def run_host(exe, wiring, out_csv, init_csv=None, timeout: float = 600.0,
             env: Optional[Dict[str, str]] = None) -> subprocess.CompletedProcess:
    """Run the host; ``env`` adds to its environment (``FMI2_HOST_EXIT``, ``fmi2_host.c``)."""
    cmd = [str(exe), str(wiring), str(out_csv)] + ([str(init_csv)] if init_csv else [])
    return subprocess.run(cmd, env={**host_env(), **(env or {})}, capture_output=True, text=True,
                          timeout=timeout)


def read_csv(path) -> Tuple[List[str], np.ndarray]:
    """Header names and the rows (2-D, time first) of a CSV the host wrote."""
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return header, data


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(description="Write the C host's wiring file for a scenario.")
    p.add_argument("scenario", type=Path)
    p.add_argument("out_dir", type=Path)
    p.add_argument("--stop", type=float, default=None, help="a shorter stop time (s)")
    p.add_argument("--algorithm", default="gauss-seidel", choices=sc.ALGORITHMS)
    args = p.parse_args(argv)
    scenario = shortened(args.scenario, args.stop) if args.stop else sc.load(args.scenario)
    wiring = write_wiring(system_of(scenario), args.out_dir, args.algorithm)
    print(f"wrote {wiring} and the unzipped FMUs in {args.out_dir / 'fmus'}")
    print("build: cc -O2 -I" + str(fmi_headers()) + f" {HOST_SOURCE} -o fmi2_host -ldl")
    print(f"run:   LD_PRELOAD={libpython()} PYTHONPATH={python_path()} ./fmi2_host {wiring} out.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
