"""The generic FMI layer, on a toy accumulator FMU (x_dot = u, y = x + gain u): the FMU contract,
plus the behaviour every adapter inherits (feedthrough, errors, model description)."""
from pathlib import Path
import zipfile
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from .contract import FmuContract
from .harness import FmuCase, Instance, built, slave_class

TOY = Path(__file__).resolve().parents[1] / "support" / "toy_fmu.py"


def toy_inputs(k, t):
    return {"u.v": np.sin(0.3 * k) + 0.1 * k}


CASE = FmuCase("Toy", params={"gain": 1.5}, inputs=toy_inputs, n_steps=12, script=TOY)


class TestToyContract(FmuContract):
    case = CASE
    other_params = {"gain": 7.0}


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return built(CASE, tmp_path_factory.mktemp("toy"))


def test_integrates_like_the_analytic_sum(toy):
    # x_{k+1} = x_k + h u_k exactly, y_k = x_k + gain u_k (feedthrough at the same instant).
    inst = Instance(toy, "t", {"gain": 1.5})
    x = 0.0
    for k in range(10):
        u = toy_inputs(k, 0.1 * k)["u.v"]
        inst.set("u.v", u)
        xo, yo = inst.get_outputs()
        assert xo == pytest.approx(x, abs=1e-15)
        assert yo == pytest.approx(x + 1.5 * u, abs=1e-15)
        inst.fmu.doStep(0.1 * k, 0.1)
        x += 0.1 * u


def test_model_structure_lists_feedthrough_dependencies(toy):
    root = ET.fromstring(zipfile.ZipFile(toy).read("modelDescription.xml"))
    names = [sv.get("name") for sv in root.find("ModelVariables")]
    deps = {names[int(u.get("index")) - 1]: u.get("dependencies")
            for u in root.find("ModelStructure/Outputs")}
    assert deps["x.v"] == ""
    assert deps["y.v"] == str(names.index("u.v") + 1)
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    assert {"m", "m/s", "1"} <= units


def test_a_choice_is_an_integer_whose_items_the_description_lists(toy):
    """Item k is the value k + 1 (the model description's annotation and the variable's own
    description say so); the model receives the item; a value that is no item is refused
    with the items named, and the model keeps its choice."""
    from components.fmi.adapter import choice_items
    root = ET.fromstring(zipfile.ZipFile(toy).read("modelDescription.xml"))
    assert choice_items(root) == {"sign": {"plus": 1, "minus": 2}}
    sv = next(sv for sv in root.find("ModelVariables") if sv.get("name") == "sign")
    assert sv[0].tag == "Integer" and sv[0].get("start") == "1"
    assert "1 plus, 2 minus" in sv.get("description")
    inst = Instance(toy, "minus", {"gain": 1.5, "sign": 2}, initialise=False)
    inst.set("u.v", 2.0)
    assert inst.get_outputs()[1] == -3.0                    # y = x - gain u
    inst.set("sign", 3)
    assert any("3 is not an item of sign: 1 (plus), 2 (minus)" in m for m in inst.log), inst.log
    assert inst.fmu.getInteger([inst.vars["sign"].valueReference]) == [2]
    inst.fmu.exitInitializationMode()
    assert inst.get_outputs()[1] == -3.0
    inst.close()


DISCARD = 2


def _status(call):
    """The FMI status of an FMPy call (FMPy raises for anything above Warning)."""
    try:
        call()
    except FMICallException as exc:
        return exc.status
    return 0


def test_non_finite_input_refuses_the_next_step_and_the_instance_recovers(toy):
    inst = Instance(toy, "nan", {})
    inst.set("u.v", float("nan"))          # accepted (pythonfmu could only say Fatal here)
    assert any("u.v" in m and "nan" in m for m in inst.log), inst.log
    assert np.isnan(inst.get_outputs()[1])  # y depends on u; x does not
    assert inst.get_outputs()[0] == 0.0
    assert _status(lambda: inst.fmu.doStep(0.0, 0.1)) == DISCARD
    assert any("refused" in m and "u.v" in m for m in inst.log), inst.log
    inst.set("u.v", 2.0)
    inst.fmu.doStep(0.0, 0.1)              # the same step, now with a finite input
    assert inst.get_outputs()[0] == pytest.approx(0.2, abs=1e-15)
    inst.close()


def test_invalid_parameter_refuses_every_step_without_going_fatal(toy):
    inst = Instance(toy, "bad", {"gain": -1.0})
    assert any("invalid parameters" in m and "gain" in m for m in inst.log), inst.log
    assert np.isnan(inst.get_outputs()).all()
    for _ in range(3):                     # repeated error returns never crash the instance
        assert _status(lambda: inst.fmu.doStep(0.0, 0.1)) == DISCARD
    inst.close()
    # A second instance must still work after the failed one.
    Instance(toy, "good", {"gain": 1.0}).close()


def test_model_failure_reads_nan_and_is_logged_with_time(toy):
    inst = Instance(toy, "boom", {})
    inst.fmu.doStep(0.0, 0.1)
    inst.set("u.v", 1e7)
    assert np.isnan(inst.get_outputs()[1])
    assert any("boom" in m and "t = 0.1" in m and "too big" in m for m in inst.log), inst.log
    inst.set("u.v", 1.0)
    assert inst.get_outputs()[1] == pytest.approx(0.0 + 2.0 * 1.0)
    inst.close()


def test_a_fixed_parameter_set_after_initialisation_is_refused_and_ignored(toy):
    inst = Instance(toy, "late", {"gain": 1.5})
    inst.set("gain", 9.0)
    assert inst.fmu.getReal([inst.vars["gain"].valueReference]) == [1.5]
    assert any("gain is fixed" in m for m in inst.log), inst.log
    inst.set("u.v", 1.0)
    assert inst.get_outputs()[1] == pytest.approx(1.5)   # the model kept the old gain
    inst.close()


def test_outputs_in_initialization_mode_come_from_the_parameters_and_inputs_set_so_far(toy):
    """The outputs a master reads during Initialization Mode (libcosim does) are the model's,
    not start values, and equal those right after it."""
    inst = Instance(toy, "init", {"gain": 3.0}, initialise=False)
    inst.set("u.v", 0.5)
    assert list(inst.get_outputs()) == [0.0, 1.5]   # y = x + gain u with the gain and input just set
    inst.set("gain", 4.0)                  # still allowed in Initialization Mode: rebuilt
    assert list(inst.get_outputs()) == [0.0, 2.0]
    inst.fmu.exitInitializationMode()
    assert list(inst.get_outputs()) == [0.0, 2.0]
    inst.close()


def test_a_time_jump_is_refused(toy):
    inst = Instance(toy, "jump", {})
    inst.fmu.doStep(0.0, 0.1)
    assert _status(lambda: inst.fmu.doStep(0.5, 0.1)) == DISCARD
    assert any("time jump" in m for m in inst.log), inst.log
    inst.fmu.doStep(0.1, 0.1)              # the contiguous step still works
    inst.close()


def test_a_state_saved_before_an_error_recovers_the_run_bit_identically(toy):
    def run(inst, k0, n):
        rows = []
        for k in range(k0, k0 + n):
            inst.set("u.v", toy_inputs(k, 0.1 * k)["u.v"])
            rows.append(inst.get_outputs())
            inst.fmu.doStep(0.1 * k, 0.1)
        return np.array(rows)
    clean = Instance(toy, "clean", {"gain": 1.5})
    expected = run(clean, 0, 8)
    inst = Instance(toy, "recover", {"gain": 1.5})
    first = run(inst, 0, 4)
    state = inst.fmu.getFMUstate()
    inst.set("u.v", float("nan"))
    assert _status(lambda: inst.fmu.doStep(0.4, 0.1)) == DISCARD
    assert _status(lambda: inst.fmu.doStep(0.4, 0.1)) == DISCARD
    inst.fmu.setFMUstate(state)
    rest = run(inst, 4, 4)
    assert np.array_equal(np.vstack([first, rest]), expected)
    inst.fmu.freeFMUstate(state)
    inst.close()
    clean.close()


def test_an_instance_is_released_when_the_host_frees_it():
    """No reference cycle keeps a slave (and its model's CasADi objects) alive after
    fmi2FreeInstance drops it: it goes without a garbage collection."""
    import gc
    import weakref
    cls = slave_class(CASE)
    gc.disable()
    try:
        slave = cls(instance_name="free")
        slave.setup_experiment(0.0)
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        model = weakref.ref(slave.model)
        ref = weakref.ref(slave)
        del slave
        assert ref() is None and model() is None
    finally:
        gc.enable()


def test_boolean_and_integer_ports_reach_the_model_as_floats_and_never_go_fatal():
    """Port types (tests/orchestrator/flags_fmu.py, in-process): a Boolean or Integer input
    is the float the model reads (true: 1.0); the outputs convert back; a call on a variable
    of another type is logged and answered instead of raising (pythonfmu's raise is
    fmi2Fatal); outputs that cannot be computed read -1 (Integer) and false (Boolean)."""
    from tests.orchestrator.flags_fmu import Flags

    slave = Flags(instance_name="flags")
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    slave.set_boolean([vr["enable"]], [True])
    slave.set_integer([vr["level"]], [4])
    assert slave._inputs["enable"].tolist() == [1.0] and slave._inputs["level"].tolist() == [4.0]
    assert slave.get_boolean([vr["seen"], vr["late"]]) == [True, False]
    assert slave.get_integer([vr["level_seen"], vr["k"]]) == [4, 0]
    assert slave.get_real([vr["x"]]) == [5.0]
    assert slave.do_step(0.0, 0.1) and slave.get_integer([vr["k"]]) == [1]
    n_log = len(slave.log_queue)
    assert slave.get_integer([vr["seen"]]) == [0] and slave.get_boolean([vr["x"]]) == [False]
    slave.set_boolean([vr["level"]], [True])           # not a Boolean: ignored
    slave.set_integer([vr["k"]], [3])                  # an output: not settable
    errors = [m.msg for m in slave.log_queue[n_log:] if m.status.name == "error" and m.category != "logAll"]
    assert len(errors) == 4 and "no Integer variable has value reference" in errors[0], errors
    assert slave._inputs["level"].tolist() == [4.0]

    def fails(t, inputs):
        raise RuntimeError("no output")
    slave.model.output = fails
    slave._stale()
    assert slave.get_integer([vr["k"], vr["level_seen"]]) == [-1, -1]
    assert slave.get_boolean([vr["late"], vr["seen"]]) == [False, False]
    assert np.isnan(slave.get_real([vr["x"]])[0])


def test_the_flags_and_codes_of_our_fmus_are_booleans_and_integers():
    """What FMPy reads from the built FMUs: the preview flag of the DSWP, the FF and the NMPC,
    the NMPC's preview_used a Boolean and its solver statistics Integers but the solve time,
    discrete and without a unit; every other port variable a Real."""
    from fmpy import read_model_description

    from components.fmi import build as fmi_build

    paths = fmi_build.ensure_built(["DSWP", "FF", "NMPC"], log=None)
    want = {("DSWP", "preview_valid"): "Boolean", ("FF", "preview_valid"): "Boolean",
            ("NMPC", "preview_valid"): "Boolean", ("NMPC", "preview_used"): "Boolean",
            ("NMPC", "stats.solve_time"): "Real"}
    want.update({("NMPC", f"stats.{s}"): "Integer" for s in ("iterations", "status", "fallback", "fallbacks",
                                                             "overruns")})
    for name, path in paths.items():
        md = read_model_description(str(path))      # validated
        for v in md.modelVariables:
            if v.causality not in ("input", "output"):
                continue
            kind = want.pop((name, v.name), "Real")
            assert v.type == kind, f"{name}.{v.name} is {v.type}, not {kind}"
            if kind != "Real":
                assert v.variability == "discrete" and v.unit is None, f"{name}.{v.name}"
    assert want == {}, f"not found: {sorted(want)}"
