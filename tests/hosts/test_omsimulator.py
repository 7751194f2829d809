"""The exported SSP archives in OpenModelica's OMSimulator, its command-line tool and its
Python API ("oms3"), as a user runs them (docs/fmi/omsimulator.md): the C-PD, FF and NMPC
loops and a W2 archive give the master's Gauss-Seidel time series of the same scenario.

OMSimulator is not on the Python registry in a form that installs here: it is built from
source (docs/fmi/omsimulator.md) and found through ``OMSIMULATOR_HOME``, its install prefix
(``bin/OMSimulator``, ``lib/OMSimulator``). Without it every test is skipped, saying so.
Each run is a separate process (OMSimulator loads its own copies of the FMU libraries)."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator import ssp
from tests.hosts import wiring as w

HOME = os.environ.get("OMSIMULATOR_HOME")
TOL = 1e-9


def _missing():
    if not HOME:
        return "OMSIMULATOR_HOME is not set (OMSimulator's install prefix; docs/fmi/omsimulator.md)"
    for part in ("bin/OMSimulator", "lib/OMSimulator/__init__.py"):
        if not (Path(HOME) / part).is_file():
            return f"OMSIMULATOR_HOME={HOME} has no {part}"
    return None


pytestmark = [pytest.mark.skipif(_missing() is not None, reason=_missing() or ""), pytest.mark.slow]

# The recipe of docs/fmi/omsimulator.md; argv: lib folder, archive, step, stop, result file,
# the initialisation graph's .dot file (or "-"), "delete" or "keep" (exit without delete()).
PYTHON_API = """
import sys
sys.path.insert(0, sys.argv[1])
from OMSimulator import SSP
from OMSimulator.capi import Capi

model = SSP(sys.argv[2]).instantiate()
model.setFixedStepSize(float(sys.argv[3]))
model.setStopTime(float(sys.argv[4]))
model.setResultFile(sys.argv[5])
if sys.argv[6] != "-":
    Capi.obj.oms_exportDependencyGraphs(b"model.root", sys.argv[6].encode(), b"event.dot", b"simulation.dot")
model.initialize()
model.simulate()
model.terminate()
if sys.argv[7] == "delete":
    model.delete()
"""


def _env(preload: bool = False):
    # the FMUs' Python packages (numpy, scipy, casadi) for the pythonfmu FMUs inside; a C++
    # host (the command-line tool) needs libpython preloaded, as the C host does
    env = {**os.environ, "PYTHONPATH": w.python_path()}
    if preload:
        env["LD_PRELOAD"] = str(w.libpython())
    return env


def _export(scenario, tmp_path, name):
    archive = tmp_path / f"{name}.ssp"
    ssp.export(scenario, archive)
    return archive


def run_cli(archive, stop, out, check=True):
    proc = subprocess.run([str(Path(HOME) / "bin" / "OMSimulator"), f"--stopTime={stop!r}",
                           f"--resultFile={out}", str(archive)], capture_output=True, text=True,
                          timeout=1800, env=_env(preload=True), cwd=out.parent)
    if check:
        assert proc.returncode == 0, f"OMSimulator exited {proc.returncode}:\n{(proc.stdout + proc.stderr)[-3000:]}"
    return proc


def run_python_api(archive, step, stop, out, graph="-", delete=True, check=True):
    script = out.parent / "oms_python_api.py"
    script.write_text(PYTHON_API)
    proc = subprocess.run([sys.executable, str(script), str(Path(HOME) / "lib"), str(archive), repr(step),
                           repr(stop), str(out), str(graph), "delete" if delete else "keep"],
                          capture_output=True, text=True, timeout=1800, env=_env(), cwd=out.parent)
    if check:
        assert proc.returncode == 0, f"the Python API run exited {proc.returncode}:\n{(proc.stdout + proc.stderr)[-3000:]}"
    return proc


def algebraic_loops(dot):
    """The strongly connected components of more than one node in a Graphviz file of
    OMSimulator's dependency graph (its algebraic loops)."""
    import re

    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    text = Path(dot).read_text()
    n = len(re.findall(r"^\s*\d+ \[label=", text, re.M))
    edges = [(int(a), int(b)) for a, b in re.findall(r"^\s*(\d+) -> (\d+)", text, re.M)]
    if not edges:
        return 0
    a, b = zip(*edges)
    graph = coo_matrix((np.ones(len(edges)), (a, b)), shape=(n, n))
    _, labels = connected_components(graph, directed=True, connection="strong")
    return int(np.sum(np.bincount(labels) > 1))


def result_columns(path, names):
    """time and the columns of ``names`` (instance.variable) of an OMSimulator result CSV,
    whose columns are named <model>.<system>.<instance>.<variable> (quoted)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip() for h in rows[0]]
    data = np.array([[float(x) for x in r] for r in rows[1:] if r])
    out = {"time": data[:, header.index("time")]}
    for name in names:
        found = [i for i, h in enumerate(header) if h == name or h.endswith("." + name)]
        assert len(found) == 1, f"{name}: columns {[header[i] for i in found]} in {header[:8]}..."
        out[name] = data[:, found[0]]
    return out


def _compare(system, got, what):
    """OMSimulator's columns at the communication points against the master's Gauss-Seidel run."""
    times, ref, result = w.master_series(system)
    assert result.status == "ok", result.message
    names = [v.full for v in system.record]
    # OMSimulator writes two rows per communication point, after the step and after the
    # exchange: the last one is the exchanged state the master records
    t = got["time"]
    idx = [int(np.flatnonzero(np.isclose(t, tk, rtol=0, atol=1e-9))[-1]) for tk in times]
    worst = (0.0, "")
    for j, name in enumerate(names):
        err = np.abs(got[name][idx] - ref[:, j])
        k = int(np.argmax(err))
        if err[k] > worst[0]:
            worst = (float(err[k]), f"{name} at t = {times[k]:g} s: {what} {got[name][idx][k]!r}, master {ref[k, j]!r}")
    assert worst[0] <= TOL, worst[1]
    return worst[0]


@pytest.mark.parametrize("loop, stop", [("cpd", 5.0), ("ff", 5.0), ("nmpc", 2.0)])
def test_the_command_line_tool_runs_each_loop_as_the_master(loop, stop, tmp_path):
    """The archive unchanged: the tool takes the system's type and step from the
    org.openmodelica annotation and applies every parameter set."""
    path = w.ROOT / "scenarios" / f"{loop}_W1.toml"
    system = w.system_of(w.shortened(path, stop))
    archive = _export(system.scenario, tmp_path, loop)
    out = tmp_path / f"{loop}.csv"
    run_cli(archive, stop, out)
    got = result_columns(out, [v.full for v in system.record])
    assert got["time"][-1] == pytest.approx(stop)
    _compare(system, got, "OMSimulator")


def test_without_its_annotation_the_command_line_tool_refuses_the_archive(tmp_path):
    """The other side of the test above: the same archive without the org.openmodelica
    system annotation does not run (the tool cannot tell the system's type)."""
    from lxml import etree

    system = w.system_of(w.shortened(w.ROOT / "scenarios" / "cpd_W1.toml", 1.0))
    archive = _export(system.scenario, tmp_path, "cpd")
    stripped = tmp_path / "stripped.ssp"
    import zipfile
    with zipfile.ZipFile(archive) as zin, zipfile.ZipFile(stripped, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "SystemStructure.ssd":
                doc = etree.fromstring(data)
                for a in doc.iter("{http://ssp-standard.org/SSP1/SystemStructureCommon}Annotation"):
                    if a.get("type") == ssp.OMS_TYPE:
                        annotations = a.getparent()
                        annotations.getparent().remove(annotations)
                data = etree.tostring(doc, xml_declaration=True, encoding="utf-8")
            zout.writestr(item, data)
    out = tmp_path / "stripped.csv"
    proc = run_cli(stripped, 1.0, out, check=False)
    assert proc.returncode != 0 or not out.exists(), proc.stdout[-2000:]


def test_the_python_api_runs_the_archive_with_no_algebraic_loop(tmp_path):
    """The docs' recipe (the step set with setFixedStepSize, the one call the archive cannot
    replace) gives the master's run; OMSimulator's initialisation graph has no algebraic loop
    with the FMUs' InitialUnknowns dependencies, and has loops when they are removed (FMI 2.0
    then reads "depends on every known")."""
    system = w.system_of(w.shortened(w.ROOT / "scenarios" / "cpd_W1.toml", 5.0))
    archive = _export(system.scenario, tmp_path, "cpd")
    out = tmp_path / "cpd.csv"
    run_python_api(archive, system.scenario.experiment.step, 5.0, out, graph=tmp_path / "init.dot")
    _compare(system, result_columns(out, [v.full for v in system.record]), "OMSimulator (Python API)")
    assert algebraic_loops(tmp_path / "init.dot") == 0
    bare = _without_initial_dependencies(archive, tmp_path / "bare.ssp")
    run_python_api(bare, system.scenario.experiment.step, 0.2, tmp_path / "bare.csv", graph=tmp_path / "bare.dot")
    assert algebraic_loops(tmp_path / "bare.dot") > 0


def _without_initial_dependencies(archive, dest):
    """A copy of the archive whose FMUs' InitialUnknowns have no dependencies attributes."""
    import io
    import re
    import zipfile

    def strip_fmu(data):
        src, buf = zipfile.ZipFile(io.BytesIO(data)), io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for item in src.infolist():
                member = src.read(item)
                if item.filename == "modelDescription.xml":
                    text = member.decode()
                    head, sep, tail = text.partition("<InitialUnknowns>")
                    tail = re.sub(r'(<Unknown index="\d+") dependencies="[^"]*" dependenciesKind="[^"]*"', r"\1", tail)
                    member = (head + sep + tail).encode()
                z.writestr(item, member)
        return buf.getvalue()

    with zipfile.ZipFile(archive) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            zout.writestr(item, strip_fmu(data) if item.filename.endswith(".fmu") else data)
    return dest


def test_a_python_api_host_that_forgets_delete_exits_cleanly(tmp_path):
    """The Python API run ended without model.delete() (the FMUs not freed by the host)."""
    system = w.system_of(w.shortened(w.ROOT / "scenarios" / "cpd_W1.toml", 1.0))
    archive = _export(system.scenario, tmp_path, "cpd")
    proc = run_python_api(archive, 0.1, 1.0, tmp_path / "keep.csv", delete=False, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_a_w2_archive_runs_w2(tmp_path):
    """The sea state is an Integer parameter, which OMSimulator's parameter-set import applies
    (it drops Strings: the W2 archive used to run W1). The W2 run equals the master's W2 run
    and differs from the W1 run by far more than the tolerance."""
    w2 = w.system_of(w.shortened(w.ROOT / "scenarios" / "cpd_W2.toml", 5.0))
    archive = _export(w2.scenario, tmp_path, "cpd_W2")
    out = tmp_path / "cpd_W2.csv"
    run_cli(archive, 5.0, out)
    got = result_columns(out, [v.full for v in w2.record])
    _compare(w2, got, "OMSimulator")
    w1 = w.system_of(w.shortened(w.ROOT / "scenarios" / "cpd_W1.toml", 5.0))
    _, ref_w1, _ = w.master_series(w1)
    names = [v.full for v in w1.record]
    assert names == [v.full for v in w2.record]
    x = names.index("vehicle.eta.x")
    assert np.abs(got["vehicle.eta.x"][-1] - ref_w1[-1, x]) > 1e-3
