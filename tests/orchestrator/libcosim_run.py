"""Run an SSP archive in libcosim (libcosimpy) and write some variables at every step as CSV.

    python libcosim_run.py FILE.ssp OUT.csv N_STEPS INSTANCE.VARIABLE [INSTANCE.VARIABLE ...]

Uses nothing of this project: libcosim reads the archive, instantiates the FMUs and steps
them with the fixed-step algorithm and the step the archive's OSP annotation gives. The CSV
has the columns step, time (s) and the variables, Reals or Integers (``vehicle.eta.x``:
instance ``vehicle``, variable ``eta.x``), rows for the steps 0 .. N_STEPS.
"""
import sys


def main(argv):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    ssp, out, n, names = argv[0], argv[1], int(argv[2]), argv[3:]
    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(ssp)
    observer = CosimObserver.create_time_series()
    execution.add_observer(observer)
    where = {}
    for full in names:
        instance, _, variable = full.partition(".")
        index = execution.slave_index_from_instance_name(instance)
        refs = {v.name.decode(): (v.reference, CosimVariableType(v.type)) for v in execution.slave_variables(index)}
        if variable not in refs:
            raise SystemExit(f"{instance} has no variable {variable!r}")
        ref, kind = refs[variable]
        if kind not in (CosimVariableType.REAL, CosimVariableType.INTEGER):
            raise SystemExit(f"{full} is a {kind.name}: libcosimpy observes time series of Reals and Integers only")
        where[full] = (index, ref, kind)
        observer.start_time_series(index, ref, kind)
    # One step more than wanted: libcosimpy 0.0.6 drops the last sample it is asked for.
    if not execution.step(n + 1):
        raise SystemExit(f"libcosim failed: {execution.status()}")
    columns, times = [], None
    for full in names:
        index, ref, kind = where[full]
        samples = (observer.time_series_real_samples if kind == CosimVariableType.REAL
                   else observer.time_series_integer_samples)
        t, steps, values = samples(index, ref, 0, n + 2)
        rows = {k: (tk, v) for tk, k, v in zip(t, steps, values) if k <= n}
        if sorted(rows) != list(range(n + 1)):
            raise SystemExit(f"libcosim returned the steps {sorted(rows)} for {full}")
        times = [rows[k][0] * 1e-9 for k in range(n + 1)]
        columns.append([rows[k][1] for k in range(n + 1)])
    with open(out, "w") as f:
        f.write(",".join(["step", "time"] + names) + "\n")
        for k in range(n + 1):
            f.write(",".join([str(k), repr(times[k])] + [repr(c[k]) for c in columns]) + "\n")


if __name__ == "__main__":
    # A normal exit: the FMUs' teardown makes it safe in libcosim too (docs/known-issues.md),
    # and the test checks the exit code.
    main(sys.argv[1:])
