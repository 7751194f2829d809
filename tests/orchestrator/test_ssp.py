"""SSP 1.0 archives (orchestrator.ssp): the export against the SSP schema and read back with
pyssp-standard, TOML -> SSP -> run equal to the TOML run, libcosim running the exported file
equal to the master's Jacobi run, and the errors for bad archives."""
import importlib.util
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator import cli, ssp
from orchestrator import scenario as sc
from orchestrator.run import run

from .helpers import scenario_text, write_scenario

ROOT = Path(__file__).resolve().parents[2]
FMUS = ("WaveField", "Vehicle", "EKF", "Reference", "CPD")
POSE = ("eta.x", "eta.depth", "eta.theta")
STOP, WARMUP = 15.0, 5.0


def short_cpd() -> sc.Scenario:
    """scenarios/cpd_W1.toml, 15 s with a 5 s warm-up: the first 10 s of its 300 s mission,
    in sea state W2 with wave seed 3 and noise seed 5 (values that differ from the FMUs'
    defaults, so that a tool ignoring the parameter sets gives other numbers)."""
    path = ROOT / "scenarios" / "cpd_W1.toml"
    data = tomllib.loads(path.read_text())
    data["experiment"].update(stop=STOP, warmup=WARMUP)
    data["sea"] = {"state": "W2", "seed": 3}
    data["noise"] = {"seed": 5}
    data["fmus"]["reference"]["parameters"] = {"mission_duration": 300.0}
    return sc.parse(data, default_name="cpd_short", base_dir=path.parent)


@pytest.fixture(scope="module")
def fmu_dir(project_fmu_dir):
    return project_fmu_dir   # the default folder, fmus/


@pytest.fixture(scope="module")
def exported(fmu_dir, tmp_path_factory):
    path = tmp_path_factory.mktemp("ssp") / "cpd_short.ssp"
    ssp.export(short_cpd(), path, fmu_dir=fmu_dir)
    return path


@pytest.fixture(scope="module")
def unpacked(exported, tmp_path_factory):
    dest = tmp_path_factory.mktemp("unpacked")
    with zipfile.ZipFile(exported) as z:
        z.extractall(dest)
    return dest


def columns(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {n: data[:, i] for i, n in enumerate(header)}


def rewrite(src: Path, dest: Path, change) -> Path:
    """A copy of the archive ``src`` with ``change(name, bytes) -> bytes or None`` applied
    to each member (None drops it)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            data = change(item.filename, zin.read(item))
            if data is not None:
                zout.writestr(item, data)
    return dest


# ---------------------------------------------------------------------------- the archive
def test_the_archive_holds_the_ssd_the_fmus_and_one_parameter_set_per_instance(exported):
    with zipfile.ZipFile(exported) as z:
        names = set(z.namelist())
    assert "SystemStructure.ssd" in names
    assert {f"resources/{m}.fmu" for m in FMUS} <= names
    assert {f"resources/{i}.ssv" for i in ("waves", "vehicle", "ekf", "reference", "controller")} <= names


def test_the_ssd_and_ssvs_validate_against_the_ssp_1_0_schema(unpacked):
    from pyssp_standard import SSD, SSV

    SSD(unpacked / "SystemStructure.ssd", mode="r").__check_compliance__()   # XSD 1.1 flavour
    for f in sorted((unpacked / "resources").glob("*.ssv")):
        SSV(f, mode="r").__check_compliance__()
    # and the plain XSD 1.0 schema of SSP 1.0
    import xmlschema
    from pyssp_standard.standard import ModelicaStandard

    xmlschema.XMLSchema10(str(ModelicaStandard.schemas["ssd"])).validate(str(unpacked / "SystemStructure.ssd"))


def test_the_step_is_where_libcosim_and_omsimulator_look_for_it(unpacked):
    """OSP's algorithm annotation on the DefaultExperiment (libcosim) and OpenModelica's on the
    system (OMSimulator takes the system's type, weakly coupled with its fixed-step master,
    from it), both with the scenario's step; every parameter set has the scenario's name, so a
    master that applies sets by name applies them all with one name."""
    from lxml import etree

    doc = etree.parse(str(unpacked / "SystemStructure.ssd")).getroot()
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon", "osp": ssp.OSP_NS, "oms": ssp.OMS_NS}
    osp = doc.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']"
                   "/osp:Algorithm/osp:FixedStepAlgorithm", ns)
    oms = doc.find("ssd:System/ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/oms:Annotations"
                   "/oms:SimulationInformation/oms:FixedStepMaster", ns)
    assert float(osp.get("baseStepSize")) == float(oms.get("stepSize")) == short_cpd().experiment.step
    assert oms.get("description") == "oms-ma"
    # OMSimulator matches qualified names: the prefix must be "oms" (declared on the root)
    assert etree.tostring(doc).count(b"<oms:FixedStepMaster ") == 1
    names = {etree.parse(str(f)).getroot().get("name") for f in (unpacked / "resources").glob("*.ssv")}
    assert names == {short_cpd().name}


def test_the_ssd_read_with_pyssp_has_the_scenarios_system(unpacked):
    from pyssp_standard import SSD, SSV

    ssd = SSD(unpacked / "SystemStructure.ssd", mode="r")
    assert ssd.version == "1.0" and ssd.name == "cpd_W1"
    comps = {c.name: c for c in ssd.system.elements}
    assert list(comps) == ["waves", "vehicle", "ekf", "reference", "controller"]   # scenario order
    assert comps["waves"].source == "resources/WaveField.fmu"
    assert comps["controller"].source == "resources/CPD.fmu"
    for name, comp in comps.items():
        assert [b.source for b in comp.parameter_bindings] == [f"resources/{name}.ssv"]
    # every scalar link of the 8 port connections: 3+3+3 (loop) + 3 (y) + 3 (mu) + 6 (x_hat)
    # + 6 (x_ref: position and velocity) + 3 (mu)
    conns = {(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in ssd.connections()}
    assert ("vehicle", "eta.depth", "waves", "eta.depth") in conns
    assert ("controller", "mu.surge", "vehicle", "mu.surge") in conns
    assert ("controller", "mu.surge", "ekf", "mu.surge") in conns
    assert ssd.check_connections(unconnected_inputs=False, connector_not_in_system=True) == []
    assert ssd.default_experiment.start_time == 0.0 and ssd.default_experiment.stop_time == STOP

    values = {}
    for f in (unpacked / "resources").glob("*.ssv"):
        values[f.stem] = {p["name"]: (p["type_name"], p["type_value"].parameter["value"])
                          for p in SSV(f, mode="r").parameters}
    # every value the scenario sets, seeds included, typed as the FMU declares them: the
    # choices as Integers, the values the FMU's model description gives their items (a tool
    # that drops String parameters still carries them)
    from orchestrator.system import choice_items
    items = choice_items(unpacked / "resources" / "WaveField.fmu")
    chosen = {"sea_state": "W2", "munk": "absolute", "drag": "absolute", "wave_inertia": "paper",
              "strip_velocity": "centre", "fluid_acceleration": "earth", "froude_krylov_moment": "none"}
    assert values["waves"] == {"wave_seed": ("Integer", "3"), "water_depth": ("Real", "54.0"),
                               **{k: ("Integer", str(items[k][v])) for k, v in chosen.items()}}
    assert items["sea_state"]["W2"] != items["sea_state"]["W1"]
    assert values["vehicle"] == {"noise_seed": ("Integer", "5"), "x0.x": ("Real", "50.0"), "x0.depth": ("Real", "8.0")}
    assert values["reference"]["mission_start"] == ("Real", repr(WARMUP))
    assert values["reference"]["mission_duration"] == ("Real", "300.0")   # the instance's own
    assert values["controller"] == {"dt": ("Real", "0.1")}


def test_load_gives_back_the_scenario(exported, tmp_path):
    original = short_cpd()
    back = ssp.load(exported, tmp_path)
    assert back.experiment == original.experiment
    assert back.record == original.record
    assert back.roles == original.roles and back.explicit_roles == original.explicit_roles
    assert list(back.fmus) == list(original.fmus)
    assert back.seeds() == original.seeds() == {"sea.seed": 3, "noise.seed": 5}
    assert back.fmus["waves"].fmu == "resources/WaveField.fmu"
    assert back.base_dir.is_relative_to(tmp_path)    # the FMUs are extracted there
    for name, spec in back.fmus.items():
        assert (back.base_dir / spec.fmu).is_file()
    # port connections come back as their scalar links
    assert len(back.connections) == 30
    assert back.connections[0].source == "vehicle.eta.x" and back.connections[0].target == "waves.eta.x"


def test_the_physics_of_a_scenario_survives_the_round_trip(fmu_dir, tmp_path):
    """The archive sets the physics parameters on the instance; read back, they give the same
    [physics], so the instances agree with it (no contradiction) and the run is the same."""
    data = dict(short_cpd().data)
    data["physics"] = {"preset": "consistent", "drag": "absolute"}
    original = sc.parse(data, default_name="cpd_short", base_dir=ROOT / "scenarios")
    path = tmp_path / "consistent.ssp"
    ssp.export(original, path, fmu_dir=fmu_dir)
    back = ssp.load(path, tmp_path / "x")
    assert sc.physics_of(back.data) == sc.physics_of(original.data)
    written = back.fmus["waves"].parameters
    assert {k: written[k] for k in ("munk", "drag", "wave_inertia")} == {
        "munk": "relative", "drag": "absolute", "wave_inertia": "full"}
    declared = {"sea_state": "Integer", "wave_seed": "Integer", "water_depth": "Real",
                **{term: "Integer" for term in sc.PHYSICS_TERMS}}
    from orchestrator.system import choice_items
    items = choice_items(back.base_dir / back.fmus["waves"].fmu)
    sc.resolve_parameters(back, "waves", declared, "", items)   # no contradiction with [physics]


def test_an_archive_without_this_projects_annotation_gets_the_toml_defaults(exported, tmp_path):
    import re

    def strip(n, d):
        if not n.endswith(".ssd"):
            return d
        return re.sub(rb'<ssc:Annotation type="org.wave-preview-nmpc.scenario">.*?</ssc:Annotation>', b"",
                      d, flags=re.S)

    back = ssp.load(rewrite(exported, tmp_path / "plain.ssp", strip), tmp_path)
    e = back.experiment
    assert (e.start, e.stop, e.step, e.warmup, e.algorithm) == (0.0, STOP, 0.1, 0.0, "gauss-seidel")
    assert back.record is None and back.explicit_roles == ()
    assert back.fmus["reference"].parameters["mission_start"] == WARMUP   # the parameter set's


# ---------------------------------------------------------------------------- round trip
@pytest.mark.slow
def test_toml_to_ssp_to_run_equals_the_toml_run(exported, fmu_dir, tmp_path):
    direct = run(short_cpd(), out_dir=tmp_path / "toml", fmu_dir=fmu_dir, figures=False)
    assert direct.ok, direct.result.message
    assert cli.main(["run", str(exported), "--out", str(tmp_path / "ssp"), "--quiet"]) == 0
    a = (tmp_path / "toml" / "timeseries.csv").read_bytes()
    b = (tmp_path / "ssp" / "timeseries.csv").read_bytes()
    assert a == b   # the same header and every value to the last bit


def test_export_command(tmp_path, fmu_dir, capsys):
    path = tmp_path / "cpd.toml"
    path.write_text((ROOT / "scenarios" / "cpd_W1.toml").read_text())
    out = tmp_path / "sub" / "cpd.ssp"
    assert cli.main(["export", str(path), "--ssp", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    with zipfile.ZipFile(out) as z:   # the parameter values the archive's SSV files hold
        n = sum(z.read(m).count(b"<ssv:Parameter ") for m in z.namelist() if m.endswith(".ssv"))
    assert n >= 11 and f"5 components, 30 connections, {n} parameter values" in printed
    assert not list(out.parent.glob("*.partial"))
    # a folder in the way of the file: a named error, exit 2
    assert cli.main(["export", str(path), "--ssp", str(tmp_path), "--quiet"]) == 2
    assert "cannot write the SSP file" in capsys.readouterr().err


def test_every_parameter_type_and_the_defaults_survive_the_round_trip(toy_fmus, tmp_path):
    # two instances of one FMU, parameters of the four FMI types, no [output] nor [metrics]
    text = scenario_text({"a": toy_fmus["Probe"], "b": toy_fmus["Probe"]}, [("a.y", "b.u")],
                         experiment="stop = 0.5\nwarmup = 0.2",
                         params={"a": '{ gain = 0.30000000000000004, noise = true, noise_seed = 7, '
                                      'fail_mode = "step", rate = 1e-300 }'})
    original = sc.load(write_scenario(tmp_path, text))
    system = ssp.export(original, tmp_path / "probe.ssp")
    with zipfile.ZipFile(tmp_path / "probe.ssp") as z:
        assert sorted(n for n in z.namelist() if n.endswith(".fmu")) == ["resources/Probe.fmu"]
    back = ssp.load(tmp_path / "probe.ssp", tmp_path)
    assert back.record is None and back.explicit_roles == () and back.roles == original.roles
    assert back.experiment == original.experiment
    a = back.fmus["a"].parameters
    assert a == system.instances["a"].parameters
    assert [type(a[k]) for k in ("gain", "noise", "noise_seed", "fail_mode", "rate")] == [float, bool, int, str, float]
    assert a["gain"] == 0.1 + 0.2 and a["rate"] == 1e-300
    assert back.fmus["b"].parameters == system.instances["b"].parameters == {"dt": 0.1, "mission_start": 0.2}
    first = run(original, out_dir=tmp_path / "toml", figures=False)
    second = run(back, out_dir=tmp_path / "ssp", figures=False)
    assert first.ok and second.ok
    assert (tmp_path / "toml" / "timeseries.csv").read_bytes() == (tmp_path / "ssp" / "timeseries.csv").read_bytes()


# ---------------------------------------------------------------------------- bad input
def run_error(path, capsys) -> str:
    assert cli.main(["run", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ")
    return err


def test_a_file_that_is_not_a_zip_archive(tmp_path, capsys):
    bad = tmp_path / "bad.ssp"
    bad.write_text("not a zip")
    assert "bad.ssp: not an SSP archive (not a readable zip file" in run_error(bad, capsys)
    assert "x.ssp' does not exist" in run_error(tmp_path / "x.ssp", capsys)
    (tmp_path / "dir.ssp").mkdir()
    assert "dir.ssp' is not a file" in run_error(tmp_path / "dir.ssp", capsys)


def test_an_archive_without_a_system_structure(exported, tmp_path, capsys):
    bad = rewrite(exported, tmp_path / "nossd.ssp", lambda n, d: None if n.endswith(".ssd") else d)
    assert "nossd.ssp: not an SSP archive: it has no SystemStructure.ssd" in run_error(bad, capsys)


def test_an_ssd_referencing_a_missing_fmu(exported, tmp_path, capsys):
    bad = rewrite(exported, tmp_path / "nofmu.ssp", lambda n, d: None if n == "resources/EKF.fmu" else d)
    err = run_error(bad, capsys)
    assert "nofmu.ssp: SystemStructure.ssd line" in err
    assert "component 'ekf': source 'resources/EKF.fmu': no such file in the archive" in err


def test_an_ssd_that_is_not_valid_ssp(exported, tmp_path, capsys):
    def drop_name(n, d):   # the required name attribute of a component
        return d.replace(b'<ssd:Component name="vehicle" ', b"<ssd:Component ", 1) if n.endswith(".ssd") else d

    err = run_error(rewrite(exported, tmp_path / "invalid.ssp", drop_name), capsys)
    assert "invalid.ssp: SystemStructure.ssd line" in err and "not valid SSP 1.0 (SSD schema)" in err
    assert "name" in err


def test_an_ssd_that_is_not_well_formed_xml(exported, tmp_path, capsys):
    cut = rewrite(exported, tmp_path / "cut.ssp", lambda n, d: d[:200] if n.endswith(".ssd") else d)
    assert "cut.ssp: SystemStructure.ssd: not well-formed XML" in run_error(cut, capsys)


def test_a_parameter_set_naming_an_unknown_parameter(exported, tmp_path, capsys):
    def rename(n, d):
        return d.replace(b'name="wave_seed"', b'name="wave_sed"') if n == "resources/waves.ssv" else d

    err = run_error(rewrite(exported, tmp_path / "typo.ssp", rename), capsys)
    assert "FMU WaveField has no parameter 'wave_sed'" in err


def test_a_connection_to_a_variable_the_fmu_does_not_have(exported, tmp_path, capsys):
    def typo(n, d):
        return d.replace(b'endConnector="eta.depth"', b'endConnector="eta.dpth"', 1) if n.endswith(".ssd") else d

    err = run_error(rewrite(exported, tmp_path / "conn.ssp", typo), capsys)
    assert ("conn.ssp: SystemStructure.ssd: connection 2 (vehicle.eta.depth -> waves.eta.dpth): "
            "instance waves (FMU WaveField) has no variable or prefix 'eta.dpth'") in err


def test_a_component_that_is_a_nested_system_is_refused(exported, tmp_path, capsys):
    def nest(n, d):
        if not n.endswith(".ssd"):
            return d
        return d.replace(b"<ssd:Elements>", b'<ssd:Elements><ssd:System name="inner"/>', 1)

    err = run_error(rewrite(exported, tmp_path / "nested.ssp", nest), capsys)
    assert "element System 'inner' is not supported (only FMU components)" in err


# ---------------------------------------------------------------------------- libcosim
needs_libcosim = pytest.mark.skipif(importlib.util.find_spec("libcosimpy") is None,
                                    reason="libcosimpy is not installed (pip install libcosimpy)")


def libcosim(ssp_path, out, n, variables):
    """The columns of ``variables`` (``instance.variable``) of a libcosim run of ``ssp_path``,
    in its own process (libcosim loads its own copies of the FMU libraries)."""
    proc = subprocess.run([sys.executable, str(Path(__file__).with_name("libcosim_run.py")), str(ssp_path),
                           str(out), str(n), *variables], capture_output=True, text=True,
                          timeout=600, env={**os.environ, "PYTHONPATH": ""})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return columns(out)


@needs_libcosim
def test_libcosim_applies_parameters_of_every_type(toy_fmus, tmp_path):
    # a Boolean (noise on), an Integer (its seed), a Real (the gain), a bound Real (dt)
    text = scenario_text({"a": toy_fmus["Probe"], "b": toy_fmus["Probe"]}, [("a.y", "b.u")],
                         experiment="stop = 1.0",
                         params={"a": '{ noise = true, noise_seed = 7, gain = 0.25, rate = 1.0 }',
                                 "b": '{ s0 = 2.0 }'},
                         extra='[output]\nrecord = ["a.n", "a.y", "b.y", "b.echo"]')
    scenario = sc.load(write_scenario(tmp_path, text))
    ssp.export(scenario, tmp_path / "probe.ssp")
    names = ["a.n.v", "a.y.a", "b.y.a", "b.echo.dt"]
    lc = libcosim(tmp_path / "probe.ssp", tmp_path / "libcosim.csv", 10, names)
    ours = run(scenario, out_dir=tmp_path / "jacobi", algorithm="jacobi", figures=False)
    assert ours.ok, ours.result.message
    ja = columns(tmp_path / "jacobi" / "timeseries.csv")
    assert np.all(ja["a.n.v"] != 0.0) and np.all(ja["b.echo.dt"] == 0.1)
    for name in names:
        np.testing.assert_allclose(lc[name], ja[name], rtol=0, atol=1e-12, err_msg=name)


@pytest.mark.slow
@needs_libcosim
def test_libcosim_runs_the_exported_file_as_the_jacobi_master(exported, fmu_dir, tmp_path):
    n = int(round(STOP / 0.1))
    pose = [f"vehicle.{p}" for p in POSE]
    lc = libcosim(exported, tmp_path / "libcosim.csv", n, pose + ["waves.zeta_buoy.value"])
    ours = run(short_cpd(), out_dir=tmp_path / "jacobi", fmu_dir=fmu_dir, algorithm="jacobi", figures=False)
    assert ours.ok, ours.result.message
    ja = columns(tmp_path / "jacobi" / "timeseries.csv")
    np.testing.assert_allclose(lc["time"], ja["time"], rtol=0, atol=1e-12)
    # The sea at the buoy depends on time and the parameter sets only (sea state W2 and wave
    # seed 3, not the defaults: a String and an Integer): libcosim applied them.
    assert np.ptp(ja["waves.zeta_buoy.value"]) > 0.1
    np.testing.assert_allclose(lc["waves.zeta_buoy.value"], ja["waves.zeta_buoy.value"], rtol=0, atol=1e-9)
    # The pose from t = 0 on: libcosim initialises by exchanging values in Initialization Mode
    # and the Jacobi master settles its t_0 exchange the same way (orchestrator.master).
    for name in pose:
        np.testing.assert_allclose(lc[name], ja[name], rtol=0, atol=1e-9, err_msg=name)
    assert ours.summary["metrics"]["loss_of_control"]["lost_control"] is False


# ---------------------------------------------------------------------------- made for a master
def _ssv_values(archive, instance):
    from pyssp_standard import SSV
    with zipfile.ZipFile(archive) as z, z.open(f"resources/{instance}.ssv") as f:
        data = f.read()
    tmp = Path(str(archive) + f".{instance}.ssv.xml")
    tmp.write_bytes(data)
    return {p["name"]: p["type_value"].parameter["value"] for p in SSV(tmp, mode="r").parameters}


@pytest.mark.slow
def test_an_archive_made_for_jacobi_compensates_the_lag_and_says_so(exported, fmu_dir, tmp_path):
    """--master jacobi: the controller's lag_steps = 2 (the two steps of delay a Jacobi master
    adds), nothing else changed, the annotation's algorithm is jacobi (our master reads it back
    and runs Jacobi); a lag_steps the scenario sets is kept."""
    plain, jacobi = exported, tmp_path / "jacobi.ssp"
    ssp.export(short_cpd(), jacobi, fmu_dir=fmu_dir, master="jacobi")
    for inst in ("waves", "vehicle", "ekf", "reference"):
        assert _ssv_values(jacobi, inst) == _ssv_values(plain, inst)
    assert _ssv_values(jacobi, "controller") == {**_ssv_values(plain, "controller"),
                                                 "lag_steps": str(ssp.JACOBI_LAG_STEPS)}
    back = ssp.load(jacobi, tmp_path / "j")
    assert back.experiment.algorithm == "jacobi" and back.fmus["controller"].parameters["lag_steps"] == 2
    data = dict(short_cpd().data)
    data["fmus"] = {**data["fmus"], "controller": {**data["fmus"]["controller"], "parameters": {"lag_steps": 1}}}
    own = sc.parse(data, default_name="own_lag", base_dir=ROOT / "scenarios")
    ssp.export(own, tmp_path / "own.ssp", fmu_dir=fmu_dir, master="jacobi")
    assert _ssv_values(tmp_path / "own.ssp", "controller")["lag_steps"] == "1"
    with pytest.raises(ssp.SspError, match="master must be one of"):
        ssp.export(short_cpd(), tmp_path / "x.ssp", fmu_dir=fmu_dir, master="parallel")


@needs_libcosim
@pytest.mark.slow
def test_every_w1_loop_made_for_jacobi_keeps_control_in_libcosim_for_600_s(tmp_path):
    """The C-PD, FF and NMPC W1 scenarios as they are (600 s), exported with --master jacobi and
    run in libcosim (the three at once, each in its own process): none loses control
    (orchestrator.outcome: |pitch| <= 90 deg, position error <= 2.5 m, no breach)."""
    from components.fmi import build
    from orchestrator.outcome import loss_of_control

    build.ensure_built(None, None, log=None)
    pose = [f"vehicle.{p}" for p in POSE]
    ref = [f"reference.x_ref.{p}" for p in ("x", "depth", "theta")]
    procs = {}
    for loop in ("cpd", "ff", "nmpc"):
        scenario = sc.load(ROOT / "scenarios" / f"{loop}_W1.toml")
        archive = tmp_path / f"{loop}_W1.ssp"
        ssp.export(scenario, archive, master="jacobi")
        n = scenario.experiment.n_steps
        assert n == 6000
        procs[loop] = subprocess.Popen(
            [sys.executable, str(Path(__file__).with_name("libcosim_run.py")), str(archive),
             str(tmp_path / f"{loop}.csv"), str(n), *pose, *ref],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": ""})
    verdicts = {}
    for loop, proc in procs.items():
        _, err = proc.communicate(timeout=3600)   # about 30 s each on two free cores
        assert proc.returncode == 0, f"{loop}: {err[-3000:]}"
        c = columns(tmp_path / f"{loop}.csv")
        assert c["time"][-1] == pytest.approx(600.0)
        verdicts[loop] = loss_of_control(c["time"], np.column_stack([c[v] for v in pose]),
                                         np.column_stack([c[v] for v in ref]))
    lost = {loop: v for loop, v in verdicts.items() if v["lost_control"]}
    assert not lost, lost
