"""Every check the master makes before any FMU is instantiated fails fast with a message
naming the culprit; the Gauss-Seidel order follows the feedthrough graph."""
import pytest

from orchestrator.system import build_system

from .fakes import fake_fmu
from .helpers import load


def system(tmp_path, *args, **kwargs):
    return build_system(load(tmp_path, *args, **kwargs), log=None)


@pytest.fixture
def probe(toy_fmus):
    return str(toy_fmus["Probe"])


def test_unknown_fmu_name(tmp_path):
    with pytest.raises(ValueError, match=r"fmus.a: unknown FMU 'NoSuchFmu'; known FMUs: \[.*'Vehicle'"):
        system(tmp_path, {"a": "NoSuchFmu"})


def test_unknown_fmu_path(tmp_path):
    with pytest.raises(ValueError, match=r"fmus.a: unknown FMU 'missing/X.fmu': no such file"):
        system(tmp_path, {"a": "missing/X.fmu"})


def test_relative_fmu_paths_are_taken_from_the_scenario_folder(tmp_path, toy_fmus):
    (tmp_path / "Probe.fmu").write_bytes(toy_fmus["Probe"].read_bytes())
    s = system(tmp_path, {"a": "Probe.fmu"})
    assert s.instances["a"].path == (tmp_path / "Probe.fmu").resolve()


def test_unknown_variable_in_a_connection(tmp_path, probe):
    with pytest.raises(ValueError, match=r"connection 1 \(a.yy -> b.u\): instance a \(FMU Probe\) "
                                         r"has no variable or prefix 'yy'"):
        system(tmp_path, {"a": probe, "b": probe}, [("a.yy", "b.u")])


@pytest.mark.parametrize("conn, culprit", [
    (("a.u", "b.u"), "'from' must be an output, a.u.a is input"),
    (("a.y", "b.s"), "'to' must be an input, b.s.a is output"),
    (("a.gain", "b.force"), "'from' must be an output, a.gain is parameter"),
])
def test_direction(tmp_path, probe, conn, culprit):
    with pytest.raises(ValueError, match=culprit):
        system(tmp_path, {"a": probe, "b": probe}, [conn])


def test_type_mismatch(tmp_path, probe):
    f = fake_fmu(tmp_path / "F.fmu", [("k", "output", "Integer", None, "0")])
    with pytest.raises(ValueError, match=r"type mismatch, f.k is Integer and a.u.a is Real"):
        system(tmp_path, {"f": str(f), "a": probe}, [("f.k", "a.u.a")])


def test_unit_mismatch_and_a_missing_unit(tmp_path, probe):
    with pytest.raises(ValueError, match=r"unit mismatch, a.s.a is in 'm' and b.force.v in 'N'"):
        system(tmp_path, {"a": probe, "b": probe}, [("a.s.a", "b.force.v")])
    # A side without a declared unit is accepted.
    f = fake_fmu(tmp_path / "F.fmu", [("z", "output", "Real", None, "0")])
    s = system(tmp_path, {"f": str(f), "b": probe}, [("f.z", "b.force.v")])
    assert [(l.source.full, l.target.full) for l in s.links] == [("f.z", "b.force.v")]


def test_prefix_blocks_pair_element_by_element_and_sizes_must_match(tmp_path, probe):
    s = system(tmp_path, {"a": probe, "b": probe}, [("a.y", "b.u")])
    assert [(l.source.full, l.target.full) for l in s.links] == [("a.y.a", "b.u.a"), ("a.y.b", "b.u.b")]
    with pytest.raises(ValueError, match=r"size mismatch, a.y has 2 variables .* and b.force has 1"):
        system(tmp_path, {"a": probe, "b": probe}, [("a.y", "b.force")])


def test_an_input_connected_twice(tmp_path, probe):
    with pytest.raises(ValueError, match=r"input b.u.a is connected twice: from a.s.a .* and from a.y.a"):
        system(tmp_path, {"a": probe, "b": probe}, [("a.s", "b.u"), ("a.y", "b.u")])


def test_an_unconnected_input_needs_a_start_value(tmp_path, probe):
    f = fake_fmu(tmp_path / "F.fmu", [("w", "input", "Real", "m", None), ("z", "output", "Real", "m", "0")])
    with pytest.raises(ValueError, match=r"input f.w of f \(FMU Fake\) is not connected and has no start value"):
        system(tmp_path, {"f": str(f), "a": probe})
    s = system(tmp_path, {"f": str(f), "a": probe}, [("a.s.a", "f.w")])   # connected: fine
    assert len(s.links) == 1


@pytest.mark.parametrize("params, culprit", [
    ("{ gian = 1.0 }", r"fmus.a.parameters: FMU Probe has no parameter 'gian'; its parameters: \["),
    ("{ noise_seed = 1.5 }", "parameter noise_seed is of type Integer, got the float 1.5"),
    ("{ noise = 1 }", "parameter noise is of type Boolean, got the int 1"),
    ("{ fail_mode = 2 }", "parameter fail_mode is of type String, got the int 2"),
    ("{ gain = \"big\" }", "parameter gain is of type Real, got the str 'big'"),
])
def test_parameter_names_and_types(tmp_path, probe, params, culprit):
    with pytest.raises(ValueError, match=culprit):
        system(tmp_path, {"a": probe}, params={"a": params})


def test_an_algebraic_loop_names_its_variables(tmp_path, probe):
    with pytest.raises(ValueError, match="algebraic loop") as err:
        system(tmp_path, {"a": probe, "b": probe}, [("a.y", "b.u"), ("b.y", "a.u")])
    cycle = str(err.value).split(": ", 1)[1].split(" -> ")
    assert cycle[0] == cycle[-1]
    # output -> input along a connection, input -> output inside an FMU, alternately
    kinds = [name.split(".")[1] for name in cycle[:-1]]
    assert sorted(set(kinds)) == ["u", "y"] and len(cycle) == 5
    assert {n.split(".")[0] for n in cycle} == {"a", "b"}


def test_a_state_output_breaks_the_loop(tmp_path, probe):
    s = system(tmp_path, {"a": probe, "b": probe}, [("a.y", "b.u"), ("b.s", "a.u")])
    visits = s.schedule("gauss-seidel").visits
    # Every feedthrough output is read after the inputs it depends on were set in that step.
    read, set_ = [], set()
    for v in visits:
        set_.update(i.full for i in v.inputs)
        for o in v.outputs:
            if o.depends_on:
                assert all(f"{o.instance}.{d}" in set_ for d in o.depends_on), o.full
            read.append(o.full)
    assert "a.y.a" in read and read.index("b.s.a") < read.index("a.y.a") < read.index("b.y.a")


def test_gauss_seidel_order_follows_feedthrough_then_scenario_order(tmp_path, probe):
    # c.y depends on c.u <- b.y, b.y depends on b.u <- a.r: the order is a, b, c whatever the
    # scenario order; d and e are independent and keep their scenario order.
    s = system(tmp_path, {"d": probe, "c": probe, "b": probe, "e": probe, "a": probe},
               [("a.r", "b.u.a"), ("b.y", "c.u")])
    assert s.order == ("d", "e", "a", "b", "c")
    assert s.schedule("jacobi").order == ("d", "c", "b", "e", "a")


def test_an_input_without_feedthrough_does_not_order(tmp_path, probe):
    # No output of the probe depends on force.v: connecting into it constrains nothing, the
    # scenario order stays and the input is set after every output has been read.
    f = fake_fmu(tmp_path / "F.fmu", [("F", "output", "Real", "N", "0")])
    s = system(tmp_path, {"p": probe, "f": str(f)}, [("f.F", "p.force.v")])
    assert s.order == ("p", "f")
    assert [i.full for i in s.schedule("gauss-seidel").late["p"]] == ["p.force.v"]


@pytest.mark.parametrize("extra, culprit", [
    ('[output]\nrecord = ["a.nothing"]', r"output.record\[0\] \(a.nothing\): instance a \(FMU Probe\) has no"),
    ('[output]\nrecord = ["a.gain"]', r"a.gain is a Real parameter; only Real, Integer, Boolean outputs and inputs"),
    ('[metrics]\npose = "a.eta"', r"metrics.pose \(a.eta\): instance a \(FMU Probe\) has no variable"),
    ('[metrics]\ncontrol = "a.y"', r"metrics.control \(a.y\): a metrics role needs 3 Real"),
])
def test_record_and_metrics_references(tmp_path, probe, extra, culprit):
    with pytest.raises(ValueError, match=culprit):
        system(tmp_path, {"a": probe}, extra=extra)


def test_absent_default_metrics_roles_are_noted(tmp_path, probe):
    s = system(tmp_path, {"a": probe})
    assert s.roles == {}
    assert any("no pose variable 'vehicle.eta'" in n for n in s.notes)
    # By default every Real output is recorded.
    assert [v.name for v in s.record] == [v.name for v in s.instances["a"].outputs()]
