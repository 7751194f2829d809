"""Speed of the NMPC loop in libcosim against the project's master (not a test).

Runs ``scenarios/nmpc_W1.toml`` shortened to ``--stop`` s (the warm-up moved to about half of
it, see ``tests/hosts/wiring.py: shortened``) in the project's master (Gauss-Seidel, its
default, and Jacobi, libcosim's algorithm) and in libcosim through libcosimpy
(``tests/hosts/cosim.py``), one after the other in this process, and prints

* wall time and real-time factor (simulated time / wall time) of the stepping loop and of the
  whole run, and the ratio libcosim / master;
* where the time goes in libcosim: per FMU, the calls per step into its ``set_real``,
  ``get_real`` and ``do_step`` (the Python side of fmi2SetReal/GetReal/DoStep), the values per
  call and the milliseconds per step. The FMUs run in this Python process (libcosim loads
  them here and pythonfmu uses the running interpreter), so the slave objects are found and
  their methods wrapped with timers after the first step (a few microseconds per call);
* the cost of a host that exchanges the NMPC's 312 scalar inputs one variable per call: a
  loop of single-value fmi2SetReal/fmi2GetReal calls against one NMPC FMU loaded with FMPy,
  against one call carrying all of them.

Target: the NMPC loop at >= 15x real time in libcosim.

    python benchmarks/bench_foreign.py [--stop 60] [--scenario scenarios/nmpc_W1.toml]
                                       [--param controller.solver=sqpmethod ...]
"""
from __future__ import annotations

import argparse
import collections
import ctypes
import gc
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.master import Master, Observer  # noqa: E402
from tests.hosts import cosim  # noqa: E402
from tests.hosts import wiring as w  # noqa: E402

RTF_TARGET = 15.0


def _slave_objects():
    """The pythonfmu slave objects living in this process (the FMUs libcosim or FMPy loaded)."""
    return [o for o in gc.get_objects()
            if any(c.__name__ == "ComponentSlave" for c in type(o).__mro__[1:])]


# NMPC solves while counting: calls, seconds, solver iterations (TrackingOcp.solve wrapped).
SOLVES = {"calls": 0, "seconds": 0.0, "iterations": 0}


def count_solves() -> None:
    """Wrap ``solve`` of every live NMPC model's problem (once; the problems are shared) and
    reset the counts."""
    clock = time.perf_counter
    for obj in _slave_objects():
        ocp = getattr(getattr(obj, "model", None), "ocp", None)
        if ocp is None or getattr(ocp.solve, "counted", False):
            continue
        real = ocp.solve

        def solve(*args, real=real, **kwargs):
            c0 = clock()
            sol = real(*args, **kwargs)
            SOLVES["seconds"] += clock() - c0
            SOLVES["calls"] += 1
            SOLVES["iterations"] += max(int(sol.iterations), 0)
            return sol
        solve.counted = True
        ocp.solve = solve
    SOLVES.update(calls=0, seconds=0.0, iterations=0)


class _CountSolves(Observer):
    def on_start(self, system, layout):   # after initialisation, before the first step
        count_solves()


def master_run(system, algorithm):
    result = Master(system, algorithm).run([_CountSolves()])
    if result.status != "ok":
        raise RuntimeError(f"master ({algorithm}) failed: {result.message}")
    return {"loop": result.wall["loop"], "total": result.wall["total"], "steps": result.steps,
            "solves": dict(SOLVES)}


def libcosim_run(system):
    """Wall times of libcosim on ``system`` and the per-FMU call breakdown."""
    t0 = time.perf_counter()
    ex = cosim.build(system)
    t_build = time.perf_counter() - t0
    t1 = time.perf_counter()
    if not ex.execution.step(1):             # libcosim initialises in its first step
        raise RuntimeError(f"libcosim: the first step failed: {cosim._last_error()}")
    t_first = time.perf_counter() - t1
    stats = collections.defaultdict(lambda: [0, 0, 0.0])   # (FMU, method) -> calls, values, s
    clock = time.perf_counter
    for obj in _slave_objects():
        name = type(obj).__name__
        for method in ("set_real", "get_real", "do_step"):
            real = getattr(obj, method)
            counts_values = method != "do_step"

            def timed(*args, real=real, entry=stats[(name, method)], counts_values=counts_values):
                c0 = clock()
                out = real(*args)
                entry[2] += clock() - c0
                entry[0] += 1
                if counts_values:
                    entry[1] += len(args[0])
                return out
            setattr(obj, method, timed)
    count_solves()
    rest = ex.n_steps - 1
    t2 = time.perf_counter()
    if not ex.execution.step(rest):
        raise RuntimeError(f"libcosim: the execution failed: {cosim._last_error()}")
    t_loop = time.perf_counter() - t2
    return {"build": t_build, "first": t_first, "loop": t_loop, "loop_steps": rest, "steps": rest,
            "total": t_build + t_first + t_loop, "stats": dict(stats), "solves": dict(SOLVES)}


def scalar_calls(system, repeats: int = 20):
    """Microseconds per fmi2SetReal/fmi2GetReal call against one NMPC FMU (FMPy), one value
    per call and all inputs in one call."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    inst = next(i for i in system.instances.values() if i.model_identifier == "NMPC")
    md = inst.model_description
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(inst.path)), modelIdentifier="NMPC",
                    instanceName="nmpc_scalar")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    by_type = collections.defaultdict(list)
    for name, value in inst.parameters.items():
        by_type[inst.variables[name].type].append((inst.variables[name].vr, value))
    for kind, setter in (("Real", fmu.setReal), ("Integer", fmu.setInteger), ("Boolean", fmu.setBoolean),
                         ("String", fmu.setString)):
        if by_type[kind]:
            vrs, vals = zip(*by_type[kind])
            setter(list(vrs), list(vals))
    fmu.exitInitializationMode()
    ins = [v for v in inst.inputs()]
    n = len(ins)
    vr = (ctypes.c_uint * n)(*[v.vr for v in ins])
    starts = [float(v.start) for v in ins]
    # Two input vectors that differ everywhere: every call stores a changed value.
    a = (ctypes.c_double * n)(*starts)
    b = (ctypes.c_double * n)(*[x + 1e-6 for x in starts])
    set_real, get_real, comp = fmu.dll.fmi2SetReal, fmu.dll.fmi2GetReal, fmu.component
    one = ctypes.c_double()
    vr_at = [ctypes.cast(ctypes.addressof(vr) + 4 * k, ctypes.POINTER(ctypes.c_uint)) for k in range(n)]
    a_at = [ctypes.cast(ctypes.addressof(a) + 8 * k, ctypes.POINTER(ctypes.c_double)) for k in range(n)]
    b_at = [ctypes.cast(ctypes.addressof(b) + 8 * k, ctypes.POINTER(ctypes.c_double)) for k in range(n)]
    clock = time.perf_counter
    single = batched = 0.0
    for r in range(repeats):
        src = a_at if r % 2 else b_at
        c0 = clock()
        for k in range(n):
            set_real(comp, vr_at[k], 1, src[k])
        single += clock() - c0
        src = b if r % 2 else a
        c0 = clock()
        set_real(comp, vr, n, src)
        batched += clock() - c0
    # Reading: one parameter per call (a value the FMU holds; reading an output would solve).
    pvr = (ctypes.c_uint * 1)(next(inst.variables[p].vr for p in inst.parameters
                                   if inst.variables[p].type == "Real"))
    c0 = clock()
    for _ in range(n * repeats):
        get_real(comp, pvr, 1, ctypes.byref(one))
    get_single = clock() - c0
    fmu.terminate()
    fmu.freeInstance()
    return {"inputs": n, "set_single_us": single / (n * repeats) * 1e6,
            "set_batched_us": batched / repeats * 1e6, "get_single_us": get_single / (n * repeats) * 1e6}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "nmpc_W1.toml")
    p.add_argument("--stop", type=float, default=60.0, help="simulated time (s)")
    p.add_argument("--param", action="append", default=[], metavar="INSTANCE.NAME=VALUE",
                   help="an FMU parameter to set (a number or a string), e.g. controller.solver=sqpmethod")
    p.add_argument("--fmu-dir", type=Path, default=None)
    args = p.parse_args(argv)
    params = {}
    for item in args.param:
        ref, _, text = item.partition("=")
        instance, _, name = ref.partition(".")
        try:
            value = int(text)
        except ValueError:
            try:
                value = float(text)
            except ValueError:
                value = text
        params.setdefault(instance, {})[name] = value
    why = cosim.available()
    if why:
        print(why)
        return 1

    system = w.system_of(w.shortened(args.scenario, args.stop, parameters=params), fmu_dir=args.fmu_dir)
    exp = system.scenario.experiment
    sim = exp.stop - exp.start
    n = exp.n_steps
    print(f"{system.scenario.name}, {sim:g} s ({n} steps, warm-up to {exp.warmup:g} s), "
          f"one run each, in this order; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    if params:
        print(f"parameters: {params}")
    master_run(system, "gauss-seidel")      # warm: NMPC code generation cache, imports
    gs = master_run(system, "gauss-seidel")
    jac = master_run(system, "jacobi")
    lc = libcosim_run(system)
    lc_loop_rtf = lc["loop_steps"] * exp.step / lc["loop"]

    rows = [("master, Gauss-Seidel", gs["loop"], sim / gs["loop"], gs["total"], sim / gs["total"]),
            ("master, Jacobi", jac["loop"], sim / jac["loop"], jac["total"], sim / jac["total"]),
            ("libcosim (Jacobi)", lc["loop"], lc_loop_rtf, lc["total"], sim / lc["total"])]
    print(f"\n{'host':24s} {'loop (s)':>9s} {'RTF loop':>9s} {'run (s)':>9s} {'RTF run':>8s}")
    for name, loop, rtf, total, rtf_total in rows:
        print(f"{name:24s} {loop:9.2f} {rtf:8.1f}x {total:9.2f} {rtf_total:7.1f}x")
    print(f"libcosim loop: {lc['loop_steps']} steps after its first (which initialises: "
          f"{lc['first']:.2f} s; adding the slaves {lc['build']:.2f} s)")
    print(f"ratio libcosim / master wall time, loop: {lc['loop'] / lc['loop_steps'] / (gs['loop'] / (n + 1)):.2f} "
          f"(Gauss-Seidel), {lc['loop'] / lc['loop_steps'] / (jac['loop'] / (n + 1)):.2f} (Jacobi), per step")
    verdict = "meets" if lc_loop_rtf >= RTF_TARGET else "misses"
    print(f"target: libcosim >= {RTF_TARGET:g}x real time: {verdict} it ({lc_loop_rtf:.1f}x)")

    print(f"\nNMPC solves in the stepping loop:")
    print(f"{'host':24s} {'per step':>9s} {'ms/solve':>9s} {'iter/solve':>11s} {'solve ms/step':>14s}")
    for name, run in (("master, Gauss-Seidel", gs), ("master, Jacobi", jac), ("libcosim (Jacobi)", lc)):
        sv = run["solves"]
        calls = max(sv["calls"], 1)
        print(f"{name:24s} {sv['calls'] / run['steps']:9.2f} {sv['seconds'] / calls * 1e3:9.2f} "
              f"{sv['iterations'] / calls:11.1f} {sv['seconds'] / run['steps'] * 1e3:14.2f}")

    steps = lc["loop_steps"]
    per_step = lc["loop"] / steps * 1e3
    print(f"\nwhere libcosim's {per_step:.2f} ms per step go (the FMUs' Python methods, per step):")
    print(f"{'FMU':10s} {'method':9s} {'calls':>6s} {'values/call':>12s} {'ms':>8s} {'share':>6s}")
    inside = 0.0
    for (fmu, method), (calls, values, sec) in sorted(lc["stats"].items(), key=lambda kv: -kv[1][2]):
        if not calls:
            continue
        ms = sec / steps * 1e3
        inside += ms
        vpc = f"{values / calls:.0f}" if method != "do_step" and calls else "-"
        print(f"{fmu:10s} {method:9s} {calls / steps:6.2f} {vpc:>12s} {ms:8.3f} {ms / per_step:6.1%}")
    print(f"{'rest':20s} {'':>6s} {'':>12s} {per_step - inside:8.3f} {(per_step - inside) / per_step:6.1%}"
          "   (libcosim, the pythonfmu C++ layer, ctypes)")

    sc = scalar_calls(system)
    print(f"\none NMPC FMU through FMPy, {sc['inputs']} Real inputs:")
    print(f"  fmi2SetReal, one value per call:  {sc['set_single_us']:.2f} us per call -> "
          f"{sc['set_single_us'] * sc['inputs'] / 1e3:.3f} ms per step for all inputs")
    print(f"  fmi2SetReal, all in one call:     {sc['set_batched_us']:.2f} us per step")
    print(f"  fmi2GetReal, one value per call:  {sc['get_single_us']:.2f} us per call")
    return 0


if __name__ == "__main__":
    sys.exit(main())
