"""The checks of ``python -m fmus check``, on the parent's side.

Each check runs its FMU only in child processes (``children.py``, ``probe.py``) and judges
what they report: a crash, a hang or a bad status is a finding, never the checker's end.
The parent never loads an FMU's library; it reads the model description and compares.
"""
from __future__ import annotations

import json
import math
import shutil
import tempfile
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

from . import children
from .children import Child
from .probe import nudge

PASS, FAIL, SKIP = "PASS", "FAIL", "SKIP"
STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
OK, WARNING, DISCARD, ERROR, FATAL = range(5)

DEFAULT_STOP = 1.0       # s, without a DefaultExperiment stopTime
DEFAULT_STEP = 0.1       # s, without a DefaultExperiment stepSize
SHORT_STEPS = 10         # steps of the checks other than "simulate"
DEFAULT_TOLERANCE = 1e-6
DEFAULT_TIMEOUT = 600.0  # s per child process


@dataclass
class Result:
    check: str
    status: str
    evidence: str
    details: Dict[str, Any] = field(default_factory=dict)


@dataclass
class Settings:
    stop: Optional[float] = None          # --stop
    inputs: Optional[Path] = None         # --inputs CSV
    repeat: int = 5                       # --repeat
    tolerance: float = DEFAULT_TOLERANCE  # --tolerance
    timeout: float = DEFAULT_TIMEOUT      # --timeout


class NotRun(Exception):
    """A child could not do what a check needs: the check fails with this evidence."""


def _float(x) -> Optional[float]:
    return None if x is None else float(x)


def plural(k: int, word: str) -> str:
    return f"{k} {word}" + ("" if k == 1 else "s")


def _fmt(x: float) -> str:
    return f"{x:.10g}"


class Context:
    """One FMU under check: its model description, the experiment, the children's work dir
    and the runs already made (a run with the same request is made once)."""

    def __init__(self, fmu: Path, settings: Settings, workdir: Path):
        from fmpy import extract, read_model_description
        self.fmu = Path(fmu).resolve()
        self.settings = settings
        self.workdir = workdir
        self.md = read_model_description(str(self.fmu), validate=False)
        if self.md.fmiVersion != "2.0" or self.md.coSimulation is None:
            raise ValueError(f"{fmu}: not an FMI 2.0 co-simulation FMU "
                             f"(fmiVersion {self.md.fmiVersion}, coSimulation {self.md.coSimulation is not None})")
        self.cs = self.md.coSimulation
        self.unzipdir = Path(extract(str(self.fmu), unzipdir=str(workdir / "fmu")))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.outputs = [v for v in self.md.modelVariables if v.causality == "output"
                        and v.type in ("Real", "Integer", "Boolean", "Enumeration")]
        self.real_inputs = [v for v in self.md.modelVariables if v.causality == "input" and v.type == "Real"]
        # inputs the dependencies and instances checks move: a Real nudged, an Integer stepped,
        # a Boolean flipped
        self.inputs = [v for v in self.md.modelVariables if v.causality == "input"
                       and v.type in ("Real", "Integer", "Boolean", "Enumeration")]
        self._experiment()
        self._runs: Dict[str, Child] = {}
        self._noisy: Optional[List[str]] = None

    def _experiment(self) -> None:
        de = self.md.defaultExperiment
        notes = []
        self.t0 = (_float(de.startTime) if de is not None else None) or 0.0
        stop = _float(de.stopTime) if de is not None else None
        step = _float(de.stepSize) if de is not None else None
        if self.settings.stop is not None:
            stop, stop_src = float(self.settings.stop), "--stop"
        elif stop is not None:
            stop_src = "DefaultExperiment"
        else:
            stop, stop_src = self.t0 + DEFAULT_STOP, "default"
        if step is not None and step > 0:
            step_src = "DefaultExperiment"
        else:
            step = min(DEFAULT_STEP, (stop - self.t0) / 10) if stop > self.t0 else DEFAULT_STEP
            step_src = "default"
        if de is None:
            notes.append("no DefaultExperiment")
        elif stop_src == "default" or step_src == "default":
            notes.append("DefaultExperiment without " + " and ".join(
                n for n, s in (("stopTime", stop_src), ("stepSize", step_src)) if s == "default"))
        self.stop, self.h = stop, step
        self.n = max(0, int(math.floor((stop - self.t0) / step + 1e-9)))
        self.n_short = max(2, min(self.n, SHORT_STEPS))
        self.experiment = (f"t = {_fmt(self.t0)} -> {_fmt(self.t0 + self.n * step)} s ({stop_src}), "
                           f"{self.n} steps of {_fmt(step)} s ({step_src})")
        self.experiment_notes = notes

    # -- children
    def request(self, probe: str, **kw) -> Dict[str, Any]:
        req = {"probe": probe, "fmu": str(self.fmu), "unzipdir": str(self.unzipdir), "t0": self.t0,
               "h": self.h, "inputs_csv": str(self.settings.inputs) if self.settings.inputs else None}
        req.update(kw)
        return req

    def probe(self, probe: str, **kw) -> Child:
        return children.run_probe(self.request(probe, **kw), self.workdir, self.settings.timeout)

    def trajectory(self, schedule: List[float], **kw) -> Child:
        """A run of one instance (made once per distinct request)."""
        req = self.request("trajectory", schedule=schedule, **kw)
        key = json.dumps(req, sort_keys=True)
        if key not in self._runs:
            self._runs[key] = children.run_probe(req, self.workdir, self.settings.timeout)
        return self._runs[key]

    def base(self) -> Child:
        """The short run with start values (or the CSV inputs), shared by several checks."""
        return self.trajectory([self.h] * self.n_short)

    def noisy(self) -> List[str]:
        """Outputs that differ between two identical runs (a wall-clock timing, say): left
        out of the comparisons, and named in the evidence."""
        if self._noisy is None:
            self._noisy = []
            a, b = self.base(), self.trajectory([self.h] * self.n_short, name="repeat")
            if a.answer and b.answer and not a.answer.get("failed") and not b.answer.get("failed"):
                ra, rb = a.answer["rows"], b.answer["rows"]
                self._noisy = [n for j, n in enumerate(self.out_names())
                               if any(_differ(x[j], y[j], None) for x, y in zip(ra, rb))]
        return self._noisy

    def noisy_note(self) -> str:
        n = self.noisy()
        if not n:
            return ""
        names = ", ".join(n[:2]) + (f" and {len(n) - 2} more" if len(n) > 2 else "")
        return f" (not compared: {names}, which differ{'s' if len(n) == 1 else ''} between two identical runs)"

    def rows_of(self, child: Child, what: str) -> List[List[float]]:
        """The output rows of a run that must work, else NotRun saying why it did not."""
        a = child.answer
        if a is None:
            raise NotRun(f"{what}: {child.died()}")
        if a.get("failed"):
            raise NotRun(f"{what}: {self.failure(a)}")
        return a["rows"]

    def failure(self, answer: Dict[str, Any]) -> str:
        f = answer["failed"]
        text = f"{f['call']} returned {STATUS[f['status']]}" if "status" in f else f["call"]
        if f.get("t") is not None and "t =" not in text:
            text += f" at t = {_fmt(f['t'])} s"
        msg = last_error(answer.get("log"))
        return text + (f" ('{msg}')" if msg else "")

    # -- values
    def is_pythonfmu(self) -> bool:
        return ("pythonfmu" in (self.md.generationTool or "").lower()
                or (self.unzipdir / "resources" / "slavemodule.txt").is_file())

    def out_names(self) -> List[str]:
        return [v.name for v in self.outputs]

    def times(self, schedule: List[float]) -> List[float]:
        ts = [self.t0]
        for h in schedule:
            ts.append(ts[-1] + h)
        return ts


def last_error(log: Optional[List[List[Any]]]) -> str:
    """The last message logged with status Error or above, shortened; a traceback or
    pythonfmu's generic "Fatal py exception" line only when there is nothing else."""
    errors = [msg.strip() for status, msg in (log or []) if status >= ERROR and msg.strip()]
    plain = [m for m in errors if not m.startswith(("Traceback", "Fatal py exception"))]
    for msg in reversed(plain or errors):
        line = msg.splitlines()[0]
        return line if len(line) <= 100 else line[:97] + "..."
    return ""


def start_value(v) -> Any:
    if v.start is None:
        return 0.0 if v.type == "Real" else 0
    if v.type == "Real":
        return float(v.start)
    if v.type in ("Integer", "Enumeration"):
        return int(v.start)
    if v.type == "Boolean":
        return v.start in ("true", "1", True)
    return v.start


def other_value(v, frac: float) -> Any:
    """A value of parameter ``v`` different from its start value."""
    base = start_value(v)
    if v.type == "Real":
        return nudge(v, base, frac)
    if v.type in ("Integer", "Enumeration"):
        hi = _float(v.max)
        return base + 1 if hi is None or base + 1 <= hi else base - 1
    if v.type == "Boolean":
        return not base
    return str(base) + "_"


def same_rows(ctx: Context, a: List[List[float]], b: List[List[float]]) -> bool:
    """Bit-identical, but for the outputs that differ between identical runs."""
    return first_difference(ctx, a, b, None) is None


def first_difference(ctx: Context, a: List[List[float]], b: List[List[float]],
                     times: Optional[List[float]], tol: Optional[float] = None) -> Optional[str]:
    """'name at t = ..: x vs y' of the first differing value (bitwise, or beyond ``tol``),
    leaving out ``ctx.noisy()``."""
    names = ctx.out_names()
    noisy = set(ctx.noisy())
    if len(a) != len(b):
        return f"{len(a)} rows vs {len(b)}"
    for k, (ra, rb) in enumerate(zip(a, b)):
        for n, x, y in zip(names, ra, rb):
            if n not in noisy and _differ(x, y, tol):
                return f"{n} at t = {_fmt(times[k]) if times else '?'} s: {x!r} vs {y!r}"
    return None


def _differ(x: float, y: float, tol: Optional[float]) -> bool:
    if math.isnan(x) or math.isnan(y):
        return not (math.isnan(x) and math.isnan(y))
    if tol is None:
        return repr(x) != repr(y)
    return abs(x - y) > tol * (1.0 + abs(y))


# ============================================================================ the checks

def check_validate(ctx: Context) -> Result:
    child = ctx.probe("validate")
    if child.answer is None:
        return Result("validate", FAIL, f"fmpy validate: {child.died()}")
    problems = child.answer["problems"]
    if not problems:
        return Result("validate", PASS, "fmpy validate: no problems")
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return Result("validate", FAIL, f"fmpy validate: {problems[0]}{more}", {"problems": problems})


def check_simulate(ctx: Context) -> Result:
    schedule = [ctx.h] * ctx.n
    child = ctx.trajectory(schedule, summary=True)
    notes = "; ".join(ctx.experiment_notes)
    prefix = (notes + ": " if notes else "") + ctx.experiment
    try:
        ctx.rows_of(child, "run")
    except NotRun as e:
        return Result("simulate", FAIL, f"{prefix}; {e}")
    bad = child.answer.get("non_finite")
    if bad is not None:
        k, j = bad
        return Result("simulate", FAIL, f"{prefix}; output {ctx.out_names()[j]} is not finite at "
                                        f"t = {_fmt(ctx.times(schedule)[k])} s")
    speed = ""
    if ctx.n and child.answer.get("seconds") is not None:
        speed = f", {1e3 * child.answer['seconds'] / ctx.n:.2g} ms per step"
    return Result("simulate", PASS, f"{prefix}; {plural(len(ctx.outputs), 'output')} finite{speed}",
                  {"seconds": child.answer.get("seconds")})


def check_init_outputs(ctx: Context) -> Result:
    if not ctx.outputs:
        return Result("init-outputs", SKIP, "no outputs")
    child = ctx.trajectory([], read_init=True)
    try:
        ctx.rows_of(child, "initialisation")
    except NotRun as e:
        return Result("init-outputs", FAIL, str(e))
    a, b = child.answer["init_row"], child.answer["post_init_row"]
    tol = ctx.settings.tolerance
    noisy = set(ctx.noisy())
    bad = [(n, x, y) for n, x, y in zip(ctx.out_names(), a, b) if n not in noisy and _differ(x, y, tol)]
    if not bad:
        return Result("init-outputs", PASS, f"{plural(len(a), 'output')} read in Initialization Mode "
                                            f"{'equals its value' if len(a) == 1 else 'equal their values'} "
                                            f"right after it (within {tol:g}){ctx.noisy_note()}")
    n, x, y = bad[0]
    more = f" (and {len(bad) - 1} more of {len(a)})" if len(bad) > 1 else ""
    return Result("init-outputs", FAIL, f"{n} is {x!r} in Initialization Mode, {y!r} right after it{more}"
                                        f"{ctx.noisy_note()}",
                  {"differ": [d[0] for d in bad]})


def _exit_summary(runs: List[Child], host: str) -> Tuple[str, str, Dict[str, Any]]:
    bad: Counter = Counter()
    tails: Dict[str, str] = {}
    for c in runs:
        if c.answer is not None and c.answer.get("failed"):
            f = c.answer["failed"]
            why = f"failed before terminate: {f['call']}" + (
                f" returned {STATUS[f['status']]}" if "status" in f else "")
        elif c.answer is None:
            why = f"{'timed out' if c.returncode is None else c.exit_text} during '{c.phase}'"
        elif c.returncode != 0:
            why = f"{c.exit_text} after free" + ("" if c.phase == "process exit" else f" ('{c.phase}')")
        else:
            continue
        bad[why] += 1
        if c.stderr_tail and why not in tails:
            tails[why] = c.stderr_tail
    n = len(runs)
    details = {"runs": n, "clean": n - sum(bad.values()), "problems": dict(bad),
               "exit_codes": [c.returncode for c in runs]}
    if not bad:
        return PASS, f"{host}: {n} of {n} runs exited 0 after terminate and free", details
    parts = []
    for why, k in bad.most_common():
        tail = f" '{tails[why]}'" if why in tails else ""
        parts.append(f"{why} x{k}{tail}")
    return FAIL, f"{host}: {sum(bad.values())} of {n} runs did not exit 0: " + "; ".join(parts), details


def check_exit_python(ctx: Context) -> Result:
    schedule = [ctx.h] * ctx.n_short
    runs = [ctx.probe("exit", schedule=schedule) for _ in range(ctx.settings.repeat)]
    status, evidence, details = _exit_summary(runs, f"FMPy (freeInstance unloads), {ctx.n_short} steps")
    return Result("exit-python", status, evidence, details)


_C_HOST: List[Tuple[Optional[Path], str]] = []  # compiled once per checker process


def _c_host() -> Tuple[Optional[Path], str]:
    if not _C_HOST:
        import atexit
        folder = Path(tempfile.mkdtemp(prefix="fmu_check_host_"))
        atexit.register(shutil.rmtree, folder, True)
        _C_HOST.append(children.build_c_host(folder))
    return _C_HOST[0]


def check_exit_c(ctx: Context) -> Result:
    from fmpy import platform, sharedLibraryExtension
    exe, how = _c_host()
    if exe is None:
        return Result("exit-c", SKIP, how)
    preload = None
    if ctx.is_pythonfmu():  # its library needs libpython's symbols from the host
        preload = children.libpython()
        if preload is None:
            return Result("exit-c", SKIP, "no shared libpython to preload (a static Python build)")
    lib = ctx.unzipdir / "binaries" / platform / (ctx.cs.modelIdentifier + sharedLibraryExtension)
    if not lib.is_file():
        return Result("exit-c", FAIL, f"no binary binaries/{platform}/{lib.name}")
    uri = (ctx.unzipdir / "resources").as_uri()
    runs = [children.run_c_host(exe, lib, ctx.md.guid, uri, ctx.t0, ctx.h, ctx.n_short, ctx.workdir,
                                ctx.settings.timeout, preload) for _ in range(ctx.settings.repeat)]
    status, evidence, details = _exit_summary(
        runs, f"C host ({how}, dlclose{', libpython preloaded' if preload else ''}), {ctx.n_short} steps, "
              f"inputs at start")
    return Result("exit-c", status, evidence, details)


def check_state(ctx: Context) -> Result:
    if not ctx.outputs:
        return Result("state", SKIP, "no outputs to compare")
    if not ctx.cs.canGetAndSetFMUstate:
        return Result("state", SKIP, "canGetAndSetFMUstate is not declared")
    n1 = ctx.n_short // 2
    n2 = ctx.n_short - n1
    serialize = bool(ctx.cs.canSerializeFMUstate)
    second = serialize and not ctx.cs.canBeInstantiatedOnlyOncePerProcess
    child = ctx.probe("state", n1=n1, n2=n2, serialize=serialize, second_instance=second)
    a = child.answer
    if a is None:
        return Result("state", FAIL, child.died())
    if a.get("failed"):
        return Result("state", FAIL, ctx.failure(a))
    times = ctx.times([ctx.h] * (n1 + n2))[n1:]
    t_save = _fmt(times[0])
    for key, what in (("restored", "after fmi2SetFMUstate"), ("deserialized", "after de-serialisation"),
                      ("second_instance", "de-serialised into a second instance")):
        if key in a and not same_rows(ctx, a["first"], a[key]):
            diff = first_difference(ctx, a["first"], a[key], times)
            return Result("state", FAIL, f"state saved at t = {t_save} s, {what}: {diff}{ctx.noisy_note()}")
    how = ("get/set and serialised" + (f" ({a['serialized_bytes']} bytes)" if "serialized_bytes" in a else "")
           + (", also into a second instance" if "second_instance" in a else "")
           if serialize else "get/set (canSerializeFMUstate not declared)")
    return Result("state", PASS, f"state saved at t = {t_save} s, {n2} steps after restoring are "
                                 f"bit-identical: {how}{ctx.noisy_note()}")


def moved_parameters(ctx: Context) -> Dict[str, float]:
    """The Real parameters moved by 1 %, as a second setting of the FMU. Kept as they are: a
    parameter equal to the step size (likely a sample time the FMU insists on) and one at 0
    (often a switch: a time limit or a noise level that is off)."""
    params = {v.name: nudge(v, start_value(v), 0.01) for v in ctx.md.modelVariables
              if v.causality == "parameter" and v.variability in ("fixed", "tunable") and v.type == "Real"
              and v.start is not None and math.isfinite(float(v.start))}
    return {k: x for k, x in params.items()
            if x != start_value(ctx.vars[k]) and start_value(ctx.vars[k]) not in (0.0, ctx.h)}


def check_instances(ctx: Context) -> Result:
    if not ctx.outputs:
        return Result("instances", SKIP, "no outputs to compare")
    schedule = [ctx.h] * ctx.n_short
    times = ctx.times(schedule)
    try:
        alone_a = ctx.rows_of(ctx.base(), "instance A alone")
    except NotRun as e:
        return Result("instances", FAIL, str(e))
    params = moved_parameters(ctx)
    overrides = {v.name: other_value(v, 0.01) for v in ctx.inputs}   # a Boolean flipped, an Integer stepped
    variants = []
    if params and overrides:
        variants.append(({"params": params, "overrides": overrides},
                         f"{plural(len(params), 'parameter')} and {plural(len(overrides), 'input')} changed"))
    if overrides:
        variants.append(({"params": {}, "overrides": overrides}, f"{plural(len(overrides), 'input')} changed"))
    if params:
        variants.append(({"params": params, "overrides": {}}, f"{plural(len(params), 'parameter')} changed"))
    same = {"params": {}, "overrides": {}}
    b_cfg, b_what, alone_b, refused = same, "the same values", alone_a, []
    for cfg, what in variants:
        child = ctx.trajectory(schedule, params=cfg["params"], overrides=cfg["overrides"])
        try:
            alone_b = ctx.rows_of(child, "B alone")
        except NotRun as e:
            refused.append(f"with {what}, B fails alone ({str(e).split(': ', 1)[-1]})")
            continue
        b_cfg, b_what = cfg, what
        break
    if b_cfg is not same and same_rows(ctx, alone_a, alone_b):
        b_what += ", outputs as A's"
    setting = f"A (start values) and B ({b_what})"
    notes = "".join("; " + r for r in refused) + ctx.noisy_note()
    details = {"b_params": b_cfg["params"], "b_inputs": b_cfg["overrides"], "refused": refused}
    pair = ctx.probe("pair", schedule=schedule, a=same, b=b_cfg)
    p = pair.answer
    if p is None:
        return Result("instances", FAIL, f"{setting} in one process: {pair.died()}{notes}", details)
    if p.get("failed"):
        return Result("instances", FAIL, f"{setting} in one process: {ctx.failure(p)} (each works alone){notes}",
                      details)
    for key, alone, name in (("a", alone_a, "A"), ("b", alone_b, "B")):
        if not same_rows(ctx, p[key], alone):
            diff = first_difference(ctx, p[key], alone, times)
            return Result("instances", FAIL, f"{setting} stepped alternately in one process: {name} differs "
                                             f"from its run alone, {diff}{notes}", details)
    return Result("instances", PASS, f"{setting} stepped alternately in one process: each bit-identical to "
                                     f"its run alone{notes}", details)


def check_reset(ctx: Context) -> Result:
    """fmi2Reset puts the instance back in its state after fmi2Instantiate (FMI 2.0: every
    variable at its start value), mid-run and after fmi2Terminate."""
    if not ctx.outputs:
        return Result("reset", SKIP, "no outputs to compare")
    schedule = [ctx.h] * ctx.n_short
    times = ctx.times(schedule)
    try:
        fresh = ctx.rows_of(ctx.base(), "a fresh instance with start values")
    except NotRun as e:
        return Result("reset", FAIL, str(e))
    params = moved_parameters(ctx)
    second = not ctx.cs.canBeInstantiatedOnlyOncePerProcess
    child = ctx.probe("reset", schedule=schedule, params=params, fresh_instance=second)
    a = child.answer
    note = ""
    if a is not None and a.get("failed") and "first" not in a and params:
        # The FMU refuses to run with its parameters moved (a sample time, a mission that must
        # fit the step): the check with start values only.
        note = f"; with {plural(len(params), 'parameter')} moved by 1 % it does not run ({ctx.failure(a)})"
        params = {}
        child = ctx.probe("reset", schedule=schedule, params=params, fresh_instance=second)
        a = child.answer
    if a is None:
        return Result("reset", FAIL, child.died() + note)
    if a.get("failed"):
        return Result("reset", FAIL, ctx.failure(a) + note)
    for name, value in a["params_after_reset"].items():
        # Against what a fresh instance reads (the start-values check compares that with the
        # model description), else against the declared start value.
        expected = a.get("params_fresh", {}).get(name, start_value(ctx.vars[name]))
        if _differ(float(value), float(expected), None):
            return Result("reset", FAIL, f"after fmi2Reset mid-run, parameter {name} reads {value!r} in "
                                         f"Initialization Mode, a fresh instance {expected!r}{note}")
    if not same_rows(ctx, a["defaults"], fresh):
        diff = first_difference(ctx, a["defaults"], fresh, times)
        return Result("reset", FAIL, f"after fmi2Reset mid-run, the run with start values differs from a "
                                     f"fresh instance's: {diff}{ctx.noisy_note()}")
    if not same_rows(ctx, a["again"], a["first"]):
        diff = first_difference(ctx, a["again"], a["first"], times)
        return Result("reset", FAIL, f"after fmi2Terminate and fmi2Reset, the run with the same "
                                     f"{plural(len(params), 'parameter')} differs from the first: {diff}"
                                     f"{ctx.noisy_note()}")
    moved = (f"{plural(len(params), 'parameter')} moved by 1 % before, read as a fresh instance's after"
             if params else "no parameter moved")
    return Result("reset", PASS, f"reset mid-run: {ctx.n_short} steps bit-identical to a fresh instance's "
                                 f"({moved}); reset after fmi2Terminate: the first run again, bit-identical"
                                 f"{note}{ctx.noisy_note()}")


def check_start_values(ctx: Context) -> Result:
    """The declared start values are the FMU's own: a master that applies them (FMPy's
    ``apply_default_start_values``, an SSP's defaults) leaves the FMU where it was."""
    declared = [v for v in ctx.md.modelVariables if v.start is not None and v.causality in ("parameter", "input")
                and v.type in ("Real", "Integer", "Boolean", "Enumeration")]
    if not declared:
        return Result("start-values", SKIP, "no parameter or input declares a start value")
    child = ctx.probe("starts")
    a = child.answer
    if a is None:
        return Result("start-values", FAIL, child.died())
    if a.get("failed"):
        return Result("start-values", FAIL, ctx.failure(a))
    for v in declared:
        got, start = a["values"][v.name], start_value(v)
        if _differ(float(got), float(start), None):
            hint = (" (16 significant digits do not always give a double back; 17 do)"
                    if v.type == "Real" and f"{got:.16g}" == v.start else "")
            return Result("start-values", FAIL, f"{v.name}: the model description says {v.start}, a fresh "
                                                f"instance reads {got!r} in Initialization Mode{hint}")
    return Result("start-values", PASS, f"{plural(len(declared), 'start value')} of parameters and inputs read "
                                        f"back bit for bit in Initialization Mode")


def check_variable_step(ctx: Context) -> Result:
    """FMI 2.0 (section 4.3.1, canHandleVariableCommunicationStepSize): an FMU that declares it
    accepts a step other than the first; its results may depend on the step (an explicit
    integrator inside), but they must converge as the step halves. One that does not declare
    it may refuse the step (below Fatal)."""
    if not ctx.outputs:
        return Result("variable-step", SKIP, "no outputs to compare")
    h, n = ctx.h, ctx.n_short
    declared = bool(ctx.cs.canHandleVariableCommunicationStepSize)
    flag = "declares canHandleVariableCommunicationStepSize" if declared else "declares a fixed step size"
    try:
        full = ctx.rows_of(ctx.base(), f"{n} steps of {_fmt(h)} s")
    except NotRun as e:
        return Result("variable-step", FAIL, str(e))
    t_half = ctx.t0 + (n - 1) * h
    at = f"h/2 = {_fmt(h / 2)} s at t = {_fmt(t_half)} s"
    split = {}
    for parts in (2, 4):   # the last step as 2 steps of h/2, then 4 of h/4, inputs held
        child = ctx.trajectory([h] * (n - 1) + [h / parts] * parts, apply=[True] * n + [False] * (parts - 1))
        a = child.answer
        if a is None:
            return Result("variable-step", FAIL, f"{flag}; steps of h/{parts} = {_fmt(h / parts)} s: {child.died()}")
        if a.get("failed"):
            f = a["failed"]
            at_split = f["call"].startswith("fmi2DoStep") and f.get("t") is not None and f["t"] >= t_half - 1e-9 * h
            if not at_split:
                return Result("variable-step", FAIL, f"{flag}; before the split step: {ctx.failure(a)}")
            st = STATUS[f["status"]]
            if f["status"] == FATAL:
                return Result("variable-step", FAIL, f"{flag}; h/{parts} at t = {_fmt(t_half)} s refused with "
                                                     f"Fatal (the instance is lost; a refusal is Discard or Error)")
            if declared:
                return Result("variable-step", FAIL, f"{flag} but refused h/{parts} at t = {_fmt(t_half)} s with {st}")
            return Result("variable-step", PASS, f"{flag} and refused {at} with {st}")
        if not declared:
            return Result("variable-step", FAIL, f"{flag} but accepted {at} with status OK")
        split[parts] = a["rows"][-1]
    tol = ctx.settings.tolerance
    noisy = set(ctx.noisy())
    t_end = _fmt(ctx.t0 + n * h)
    # e1 = |y(h/2) - y(h)|, e2 = |y(h/4) - y(h/2)|: converging when e2 is below e1 (a first-order
    # method halves it, a step-independent FMU has both within the tolerance)
    worst, slowest, diverging = 0.0, None, []
    for nm, y1, y2, y4 in zip(ctx.out_names(), full[-1], split[2], split[4]):
        if nm in noisy:
            continue
        scale = 1.0 + abs(y4)
        e1, e2 = abs(y2 - y1) / scale, abs(y4 - y2) / scale
        worst = max(worst, e1)
        if e2 <= tol:
            continue
        if not e2 <= 0.75 * e1:
            diverging.append((nm, y1, y2, y4))
        elif slowest is None or e2 / e1 > slowest[1]:
            slowest = (nm, e2 / e1)
    details = {"not_converging": {nm: [y1, y2, y4] for nm, y1, y2, y4 in diverging},
               "largest_relative_difference": worst}
    if diverging:
        nm, y1, y2, y4 = diverging[0]
        more = f" (and {len(diverging) - 1} more)" if len(diverging) > 1 else ""
        return Result("variable-step", FAIL, f"{flag}; the results do not converge as the step halves: {nm} at "
                                             f"t = {t_end} s is {y1!r} (h), {y2!r} (h/2), {y4!r} (h/4){more}"
                                             f"{ctx.noisy_note()}", details)
    how = (f"results within {tol:g} of one step (largest relative difference {worst:.2g})" if slowest is None
           else f"results converge as the step halves (slowest: {slowest[0]}, difference ratio {slowest[1]:.2g})")
    return Result("variable-step", PASS, f"{flag}; steps of h/2 and h/4 from t = {_fmt(t_half)} s accepted, "
                                         f"{how}{ctx.noisy_note()}", details)


def _parameters(ctx: Context, variability: str) -> List[Any]:
    return [v for v in ctx.md.modelVariables if v.causality == "parameter" and v.variability == variability
            and v.type in ("Real", "Integer", "Boolean", "Enumeration")]


def check_fixed_parameter(ctx: Context) -> Result:
    fixed = _parameters(ctx, "fixed")
    if not fixed:
        return Result("fixed-parameter", SKIP, "no fixed parameter")
    v = fixed[0]
    value = other_value(v, 0.1)
    child = ctx.probe("fixed_parameter", parameter=v.name, value=value)
    a = child.answer
    what = f"{v.name} = {value!r} set after initialisation"
    if a is None:
        return Result("fixed-parameter", FAIL, f"{what}: {child.died()}")
    if a.get("failed"):
        return Result("fixed-parameter", FAIL, f"before setting {v.name}: {ctx.failure(a)}")
    st = a["set_status"]
    if st >= DISCARD:
        lost = " (Fatal: the instance is lost)" if st == FATAL else ""
        return Result("fixed-parameter", PASS, f"{what}: refused with {STATUS[st]}{lost}")
    if a.get("get_status", OK) > WARNING:
        return Result("fixed-parameter", FAIL, f"{what}: status {STATUS[st]}, then reading it back returned "
                                               f"{STATUS[a['get_status']]}")
    unchanged = a["readback"] == a["before"]
    err = last_error(a.get("log"))
    if unchanged and err:
        return Result("fixed-parameter", PASS, f"{what}: status {STATUS[st]}, value unchanged "
                                               f"({a['before']!r}), error logged ('{err}')")
    if unchanged:
        return Result("fixed-parameter", FAIL, f"{what}: status {STATUS[st]}, value unchanged but no "
                                               f"error-level message")
    return Result("fixed-parameter", FAIL, f"{what}: accepted with status {STATUS[st]}, reads back "
                                           f"{a['readback']!r} (was {a['before']!r})"
                                           + (f", logged '{err}'" if err else ", nothing logged"))


TUNABLES_TRIED = 3  # tunable parameters tried in turn until one has a visible effect


def check_tunable_parameter(ctx: Context) -> Result:
    if not ctx.outputs:
        return Result("tunable-parameter", SKIP, "no outputs to compare")
    tunable = _parameters(ctx, "tunable")
    if not tunable:
        return Result("tunable-parameter", SKIP, "no tunable parameter")
    try:
        ref = ctx.rows_of(ctx.base(), "the run with start values")
    except NotRun as e:
        return Result("tunable-parameter", FAIL, str(e))
    invisible = []
    for v in tunable[:TUNABLES_TRIED]:
        r = _tunable(ctx, v, ref)
        if r is not None:
            if invisible:
                r.evidence += f" ({', '.join(invisible)}: no visible effect)"
            return r
        invisible.append(v.name)
    return Result("tunable-parameter", SKIP, f"{', '.join(invisible)}: no output changed, set before or after "
                                             f"initialisation (no visible effect in this run)")


def _tunable(ctx: Context, v, ref) -> Optional[Result]:
    """The verdict on one tunable parameter, or None when it has no visible effect."""
    value = other_value(v, 0.1)
    schedule = [ctx.h] * ctx.n_short
    times = ctx.times(schedule)
    k = 1
    what = f"{v.name} = {value!r} set at t = {_fmt(times[k])} s"
    late = ctx.trajectory(schedule, late=[[k, v.name, value]])
    a = late.answer
    if a is None:
        return Result("tunable-parameter", FAIL, f"{what}: {late.died()}")
    if a.get("failed"):
        if len(a.get("late_status", [])) == 1 and a["late_status"][0] > WARNING:
            return Result("tunable-parameter", FAIL, f"{what}: refused with {STATUS[a['late_status'][0]]}")
        return Result("tunable-parameter", FAIL, f"{what}: {ctx.failure(a)}")
    rows = a["rows"]
    noisy = set(ctx.noisy())
    changed = [nm for j, nm in enumerate(ctx.out_names()) if nm not in noisy
               and any(_differ(r[j], q[j], None) for r, q in zip(rows[k:], ref[k:]))]
    if changed:
        more = f" (and {len(changed) - 1} more)" if len(changed) > 1 else ""
        return Result("tunable-parameter", PASS, f"{what} after initialisation: applied, {changed[0]}{more} "
                                                 f"changed")
    early = ctx.trajectory(schedule, params={v.name: value})
    try:
        rows_early = ctx.rows_of(early, f"{v.name} set before initialisation")
    except NotRun:
        return None
    if same_rows(ctx, rows_early, ref):
        return None
    diff = first_difference(ctx, rows_early, ref, times)
    return Result("tunable-parameter", FAIL, f"{what} after initialisation: accepted (status OK) but no output "
                                             f"changed; set before initialisation it changes {diff.split(' at ')[0]}")


def check_nan_input(ctx: Context) -> Result:
    if not ctx.real_inputs:
        return Result("nan-input", SKIP, "no Real input")
    v = ctx.real_inputs[0]
    child = ctx.probe("nan_input", input=v.name)
    a = child.answer
    what = f"{v.name} = NaN after one step"
    if a is None:
        return Result("nan-input", FAIL, f"{what}: {child.died()}")
    if a.get("failed"):
        return Result("nan-input", FAIL, f"before the NaN: {ctx.failure(a)}")
    s1, s2 = a["set_status"], a.get("step_status")
    seen = f"set {STATUS[s1]}" + (f", next fmi2DoStep {STATUS[s2]}" if s2 is not None else "")
    if max(s1, s2 or 0) == FATAL:
        return Result("nan-input", FAIL, f"{what}: {seen} (a refusal must be below Fatal)")
    if s1 < DISCARD and (s2 is None or s2 < DISCARD):
        return Result("nan-input", FAIL, f"{what}: accepted ({seen})")
    g = a.get("get_status")
    if g is None or g > WARNING:
        return Result("nan-input", FAIL, f"{what}: refused ({seen}), then fmi2Get returned "
                                         f"{STATUS[g] if g is not None else 'nothing'}")
    return Result("nan-input", PASS, f"{what}: refused ({seen}); fmi2Get afterwards {STATUS[g]}")


def check_dependencies(ctx: Context) -> Result:
    if not ctx.inputs:
        return Result("dependencies", SKIP, "no Real, Integer or Boolean input")
    declared = {u.variable.name: {d.name for d in u.dependencies}
                for u in ctx.md.outputs if u.dependencies is not None}
    if not declared:
        return Result("dependencies", SKIP, "no output declares its dependencies (each may depend on every input)")
    n = min(2, ctx.n_short)
    child = ctx.probe("dependencies", n=n, inputs=[v.name for v in ctx.inputs])
    a = child.answer
    t = _fmt(ctx.t0 + n * ctx.h)
    if a is None:
        return Result("dependencies", FAIL, child.died())
    if a.get("failed"):
        return Result("dependencies", FAIL, ctx.failure(a))
    unsteady = set(a["unsteady"])
    bad = [(out, inp) for inp, moved in a["moved"].items() for out in moved
           if out in declared and inp not in declared[out] and out not in unsteady]
    note = (f"; not judged: {', '.join(sorted(unsteady)[:2])}{' and more' if len(unsteady) > 2 else ''}, "
            f"which change{'s' if len(unsteady) == 1 else ''} on a repeated read" if unsteady else "")
    if bad:
        out, inp = bad[0]
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        return Result("dependencies", FAIL, f"at t = {t} s, {out} moved when {inp} was perturbed but does not "
                                            f"declare it{more}{note}", {"undeclared": bad})
    moved = sorted({o for m in a["moved"].values() for o in m} - unsteady)
    said = (f"each of the {plural(len(moved), 'output')} that moved declares it" if moved
            else "no output moved")
    return Result("dependencies", PASS, f"at t = {t} s, {plural(len(a['moved']), 'input')} perturbed in turn: "
                                        f"{said}{note}")


CHECKS: Dict[str, Tuple[Callable[[Context], Result], str]] = {
    "validate": (check_validate, "fmpy validate (the model description)"),
    "simulate": (check_simulate, "instantiate, initialise and step to the stop time"),
    "init-outputs": (check_init_outputs, "outputs in Initialization Mode equal those right after it"),
    "exit-python": (check_exit_python, "an FMPy process exits 0 after terminate and freeInstance"),
    "exit-c": (check_exit_c, "a plain C host exits 0 after terminate, free and dlclose"),
    "state": (check_state, "a run restored from a saved (and serialised) state is bit-identical"),
    "instances": (check_instances, "two instances in one process are independent"),
    "reset": (check_reset, "fmi2Reset returns an instance to its state after instantiation"),
    "start-values": (check_start_values, "the declared start values are what a fresh instance reads"),
    "variable-step": (check_variable_step, "shorter steps are accepted (results converging as the step halves) or "
                                           "refused, as declared"),
    "fixed-parameter": (check_fixed_parameter, "a fixed parameter set after initialisation is refused"),
    "tunable-parameter": (check_tunable_parameter, "a tunable parameter set after initialisation is applied"),
    "nan-input": (check_nan_input, "a NaN input is refused below Fatal and the instance still answers"),
    "dependencies": (check_dependencies, "perturbing an input moves only the outputs that declare it"),
}


# What each check is grounded on: a clause of the FMI 2.0 standard, or a policy (this
# project's, not FMI's). A policy check is reported apart and counted only with --strict.
GROUNDS: Dict[str, str] = {
    "validate": "FMI 2.0 model description schema (fmiModelDescription)",
    "simulate": "FMI 2.0 co-simulation calling sequence (fmi2Instantiate ... fmi2DoStep ... fmi2Terminate)",
    "init-outputs": 'FMI 2.0 state machine: outputs with initial="calculated" are readable in '
                    "Initialization Mode",
    "exit-python": "FMI 2.0 fmi2FreeInstance: after it the host may unload the library and exit",
    "exit-c": "FMI 2.0 fmi2FreeInstance: after it the host may unload the library and exit",
    "state": "FMI 2.0 fmi2GetFMUstate/fmi2SetFMUstate/fmi2SerializeFMUstate (canGetAndSetFMUstate, "
             "canSerializeFMUstate)",
    "instances": "FMI 2.0 fmi2Instantiate (canBeInstantiatedOnlyOncePerProcess = false)",
    "reset": "FMI 2.0 fmi2Reset: the instance as after fmi2Instantiate",
    "start-values": "FMI 2.0 ScalarVariable start (initial exact or approx)",
    "variable-step": "FMI 2.0 CoSimulation canHandleVariableCommunicationStepSize",
    "fixed-parameter": 'FMI 2.0 variability="fixed": not changed after initialisation',
    "tunable-parameter": 'FMI 2.0 variability="tunable": changed between steps',
    "nan-input": "policy: a non-finite input is refused (FMI 2.0 says nothing of NaN)",
    "dependencies": "FMI 2.0 ModelStructure/Outputs dependencies",
}
POLICY_CHECKS = tuple(name for name, ground in GROUNDS.items() if ground.startswith("policy"))


def counted(results: List[Result], strict: bool = False) -> int:
    """The failures that count: every FMI check's, a policy check's only when ``strict``."""
    return sum(r.status == FAIL and (strict or r.check not in POLICY_CHECKS) for r in results)


def check_fmu(fmu: Path, settings: Optional[Settings] = None, only: Optional[List[str]] = None,
              report: Optional[Callable[[Result], None]] = None) -> Tuple[Context, List[Result]]:
    """Run the checks (all, or ``only``) on one FMU; ``report`` is called with each result."""
    settings = settings or Settings()
    tmp = Path(tempfile.mkdtemp(prefix="fmu_check_"))
    try:
        try:
            ctx = Context(Path(fmu), settings, tmp / "work")
        except ValueError:
            raise
        except Exception as e:  # a missing file, a bad zip, a model description FMPy cannot read
            raise ValueError(f"{type(e).__name__}: {e}") from e
        results = []
        for name in (only or list(CHECKS)):
            fn = CHECKS[name][0]
            try:
                r = fn(ctx)
            except NotRun as e:
                r = Result(name, FAIL, str(e))
            results.append(r)
            if report:
                report(r)
        return ctx, results
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def results_json(ctx: Context, results: List[Result], strict: bool = False) -> Dict[str, Any]:
    return {
        "fmu": str(ctx.fmu),
        "model": ctx.cs.modelIdentifier,
        "experiment": {"start": ctx.t0, "stop": ctx.t0 + ctx.n * ctx.h, "step": ctx.h, "steps": ctx.n,
                       "notes": ctx.experiment_notes},
        "settings": {"repeat": ctx.settings.repeat, "tolerance": ctx.settings.tolerance,
                     "inputs": str(ctx.settings.inputs) if ctx.settings.inputs else None},
        "results": [dict(asdict(r), ground=GROUNDS.get(r.check, "")) for r in results],
        "failures": counted(results, strict),
        "strict": strict,
    }
