"""Boolean and Integer ports end to end: declared by the adapter (read by FMPy), exchanged by the
master with fmi2Get/SetBoolean and fmi2Get/SetInteger in both algorithms, recorded as 1 / 0,
carried through an SSP archive and libcosim, and a connection between types refused.

The system is two instances of the flags FMU (flags_fmu.py), a -> b with a.late -> b.enable
(Boolean) and a.k -> b.level (Integer); the expected values follow from the FMU's definition:
a.k(t_k) = k and a.late(t_k) = (t_k >= threshold)."""
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description

from orchestrator import scenario as sc
from orchestrator import ssp
from orchestrator.run import run
from orchestrator.system import SystemError_, build_system

from .helpers import scenario_text, write_scenario
from .test_ssp import columns, libcosim, needs_libcosim

STOP, H, THRESHOLD = 1.0, 0.1, 0.25
RECORD = '[output]\nrecord = ["a.k", "a.late", "b.enable", "b.level", "b.seen", "b.level_seen", "b.x"]'


def flags_scenario(tmp_path, fmu, connections=(("a.late", "b.enable"), ("a.k", "b.level")), extra=RECORD):
    text = scenario_text({"a": fmu, "b": fmu}, connections, experiment=f"stop = {STOP}", extra=extra)
    return sc.load(write_scenario(tmp_path, text))


def expected(lag: int = 0):
    """Columns of RECORD at t_k = k h; b's feedthrough outputs ``lag`` steps behind a's."""
    k = np.arange(round(STOP / H) + 1)
    t = k * H
    late = (t >= THRESHOLD - 1e-9).astype(float)
    k_in = np.maximum(k - lag, 0).astype(float)
    late_in = np.concatenate([late[:1]] * lag + [late[:len(late) - lag]]) if lag else late
    return {"a.k": k.astype(float), "a.late": late, "b.enable": late, "b.level": k.astype(float),
            "b.seen": late_in, "b.level_seen": k_in, "b.x": k_in + late_in}


def test_the_model_description_declares_the_flags_and_counts(flags_fmu):
    md = read_model_description(str(flags_fmu))      # validated by FMPy
    kinds = {v.name: (v.type, v.causality, v.variability, v.start) for v in md.modelVariables}
    assert kinds["enable"] == ("Boolean", "input", "discrete", "false")
    assert kinds["level"] == ("Integer", "input", "discrete", "0")
    assert kinds["late"][:3] == ("Boolean", "output", "discrete")
    assert kinds["k"][:3] == ("Integer", "output", "discrete")
    assert kinds["x"][:3] == ("Real", "output", "continuous")
    deps = {o.variable.name: [d.name for d in o.dependencies] for o in md.outputs}
    assert deps["seen"] == ["enable"] and deps["level_seen"] == ["level"] and deps["k"] == []


@pytest.mark.parametrize("algorithm, lag", [("gauss-seidel", 0), ("jacobi", 1)])
def test_booleans_and_integers_cross_the_master(flags_fmu, tmp_path, algorithm, lag):
    # Jacobi: b's feedthrough outputs at t_k come from the inputs set at t_(k-1)
    outcome = run(flags_scenario(tmp_path, flags_fmu), out_dir=tmp_path / "out", algorithm=algorithm,
                  figures=False)
    assert outcome.ok, outcome.result.message
    got = columns(tmp_path / "out" / "timeseries.csv")
    for name, want in expected(lag).items():
        np.testing.assert_array_equal(got[name], want, err_msg=name)
    # recorded as a flag in a Real was: 1 and 0
    text = (tmp_path / "out" / "timeseries.csv").read_text().splitlines()
    assert text[1].split(",")[1:3] == ["0", "0"] and text[-1].split(",")[1:3] == ["10", "1"]


def test_an_unconnected_boolean_input_records_its_start(flags_fmu, tmp_path):
    scenario = flags_scenario(tmp_path, flags_fmu, connections=[("a.k", "b.level")],
                              extra='[output]\nrecord = ["b.enable", "b.seen"]')
    outcome = run(scenario, out_dir=tmp_path / "out", figures=False)
    assert outcome.ok, outcome.result.message
    got = columns(tmp_path / "out" / "timeseries.csv")
    assert np.all(got["b.enable"] == 0.0) and np.all(got["b.seen"] == 0.0)
    assert any("b.enable" in n and "(false)" in n for n in outcome.system.notes), outcome.system.notes


@pytest.mark.parametrize("source, target, found", [
    ("a.x", "b.enable", "a.x is Real and b.enable is Boolean"),
    ("a.late", "b.level", "a.late is Boolean and b.level is Integer"),
])
def test_a_connection_between_types_is_refused_naming_it(flags_fmu, tmp_path, source, target, found):
    scenario = flags_scenario(tmp_path, flags_fmu, connections=[(source, target)])
    with pytest.raises(SystemError_) as exc:
        build_system(scenario, log=None)
    assert f"connection 1 ({source} -> {target}): type mismatch, {found}" in str(exc.value)


def test_an_ssp_archive_carries_the_boolean_and_integer_connections(flags_fmu, tmp_path):
    scenario = flags_scenario(tmp_path, flags_fmu)
    ssp.export(scenario, tmp_path / "flags.ssp")
    with zipfile.ZipFile(tmp_path / "flags.ssp") as z:
        ssd = z.read("SystemStructure.ssd").decode()
    # the connectors carry the types (SSP 1.0: ssc:Boolean, ssc:Integer)
    import re
    connector = {m.group(1): m.group(2) for m in
                 re.finditer(r'<ssd:Connector name="([^"]+)" kind="[a-z]+">\s*<ssc:(\w+)', ssd)}
    assert connector["late"] == connector["enable"] == "Boolean"
    assert connector["k"] == connector["level"] == "Integer" and connector["x"] == "Real"
    assert 'startConnector="late"' in ssd and 'endConnector="enable"' in ssd
    back = ssp.load(tmp_path / "flags.ssp", tmp_path)
    first = run(scenario, out_dir=tmp_path / "toml", figures=False)
    second = run(back, out_dir=tmp_path / "ssp", figures=False)
    assert first.ok and second.ok, (first.result.message, second.result.message)
    assert (tmp_path / "toml" / "timeseries.csv").read_bytes() == (tmp_path / "ssp" / "timeseries.csv").read_bytes()


@needs_libcosim
def test_libcosim_carries_the_boolean_and_integer_connections_of_the_archive(flags_fmu, tmp_path):
    scenario = flags_scenario(tmp_path, flags_fmu)
    ssp.export(scenario, tmp_path / "flags.ssp")
    n = round(STOP / H)
    # libcosimpy observes Reals and Integers; b.x = level + enable carries the Boolean
    lc = libcosim(tmp_path / "flags.ssp", tmp_path / "libcosim.csv", n, ["a.k", "b.level_seen", "b.x"])
    want = expected(lag=1)     # libcosim steps Jacobi style
    for name in ("a.k", "b.level_seen", "b.x"):
        np.testing.assert_array_equal(lc[name], want[name], err_msg=name)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_c_host_exchanges_booleans_and_integers_as_the_master(flags_fmu, tmp_path, algorithm):
    from tests.hosts import wiring as w

    host = w.host_or_skip(tmp_path)
    system = w.system_of(flags_scenario(tmp_path, flags_fmu))
    times, want, result = w.master_series(system, algorithm)
    assert result.status == "ok", result.message
    # peek: it also reads every output before setting the inputs, with fmi2GetBoolean/Integer
    proc = w.run_host(host, w.write_wiring(system, tmp_path / "wiring", algorithm, peek=True), tmp_path / "out.csv")
    assert proc.returncode == 0, proc.stderr[-3000:]
    header, data = w.read_csv(tmp_path / "out.csv")
    assert header == ["time"] + [v.full for v in system.record]
    np.testing.assert_array_equal(data[:, 1:], want)
    lag = 1 if algorithm == "jacobi" else 0
    np.testing.assert_array_equal(data[:, header.index("b.x")], expected(lag)["b.x"])


def test_libcosim_through_its_api_connects_by_type(flags_fmu, tmp_path):
    from tests.hosts import cosim

    if cosim.available():
        pytest.skip(cosim.available())
    system = build_system(flags_scenario(tmp_path, flags_fmu), log=None)
    # outputs (libcosim observes an input as the FMU holds it, the master records its source)
    observed = [v for v in system.record if v.type in cosim.OBSERVED and v.causality == "output"]
    assert [v.full for v in observed] == ["a.k", "b.level_seen", "b.x"]
    _, data, _ = cosim.run(system, observed)
    want = expected(lag=1)       # libcosim steps Jacobi style
    for j, v in enumerate(observed):
        np.testing.assert_array_equal(data[:, j], want[v.full], err_msg=v.full)
