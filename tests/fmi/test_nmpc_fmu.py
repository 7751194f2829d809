"""NMPC FMU group: the FMU contract on an estimate closing in on a moving reference with a
wave-load preview that becomes valid mid-way (with ``timing`` off, so that every output is
reproducible bit for bit), and the FMU's own checks: the solve time, the fallback outputs
and an invalid horizon, through FMPy."""
import numpy as np
import pytest

from fmpy import read_model_description

from components.fmi.adapter import HORIZON_MAX

from .contract import FmuContract
from .harness import FmuCase, Instance, built, real_outputs, run_fmu, run_model, slave_class

ROWS = range(HORIZON_MAX + 1)


def estimate_reference_preview(k, t):
    values = {"x_hat.x": 49.7 + 0.02 * k, "x_hat.depth": 8.3 - 0.01 * k, "x_hat.theta": 0.05 * np.sin(0.4 * k),
              "x_hat.u": 0.05, "x_hat.w": -0.02, "x_hat.q": 0.01,
              "preview_valid": 1.0 if k >= 10 else 0.0}
    for j in ROWS:
        values[f"x_ref_horizon[{j}].x"] = 50.0 + 0.01 * (k + j)
        values[f"x_ref_horizon[{j}].depth"] = 8.0
        values[f"x_ref_horizon[{j}].theta"] = 0.0
        values[f"tau_pred[{j}].X"] = 20.0 * np.sin(0.6 * (t + 0.1 * j))
        values[f"tau_pred[{j}].Z"] = -15.0 * np.cos(0.6 * (t + 0.1 * j))
        values[f"tau_pred[{j}].M"] = 0.5
        # A Munk-like load Jacobian (the consistent physics): the linearised problem through FMI.
        values[f"dtau_dnu[{j}].dM_du"] = 6.0 * np.cos(0.6 * (t + 0.1 * j))
        values[f"dtau_dnu[{j}].dM_dw"] = -4.0
        values[f"dtau_dnu[{j}].dX_dq"] = 1.5
    return values


class TestNmpcFmu(FmuContract):
    case = FmuCase("NMPC", params={"timing": False}, inputs=estimate_reference_preview, n_steps=20)
    other_params = {"solver": "sqpmethod", "Q.theta": 5.0e4, "P.theta": 5.0e4}


class TestNmpcFmuRti(FmuContract):
    """The contract with the real-time iteration, its line search and the soft state set
    (components.control.nmpc_rti): DAQP and the compiled merit function loaded in the FMU's
    process; the linearisation point, the multipliers and the prepared QP's parameters are
    FMU state (restored bit for bit)."""
    case = FmuCase("NMPC", params={"timing": False, "solver": "rti", "pitch_max": 0.1745, "pitch_rate_max": 0.5236,
                                   "line_search": True},
                   inputs=estimate_reference_preview, n_steps=20)
    other_params = {"solver": "sqp", "line_search": False}

    @pytest.mark.slow
    def test_validates(self, fmu):   # 3-5 s; the same model description as TestNmpcFmu's
        super().test_validates(fmu)


class TestNmpcFmuLagCompensated(FmuContract):
    """The contract with the Jacobi lag compensation on (components.control.lag): the held
    outputs and the command history are FMU state too."""
    case = FmuCase("NMPC", params={"timing": False, "lag_steps": 2}, inputs=estimate_reference_preview,
                   n_steps=20)
    other_params = {"lag_steps": 1}


def output_index(name):
    cls = slave_class(TestNmpcFmu.case)
    names = [n for p in cls.OUTPUTS for n in p.fmi_names()]
    return names.index(name)


@pytest.fixture(scope="module")
def fmu():
    from components.fmi import build as fmi_build
    return built(TestNmpcFmu.case, fmi_build.default_fmu_dir())


def test_solve_time_is_reported_and_nothing_else_differs(fmu):
    """With timing on (the default) stats.solve_time is the positive wall time of each solve
    and every other output equals the in-process model's."""
    case = FmuCase("NMPC", inputs=estimate_reference_preview, n_steps=6)
    rows = run_fmu(fmu, case)
    model, _ = run_model(case)
    col = output_index("stats.solve_time")
    assert np.all(rows[:, col] > 0.0) and np.all(rows[:, col] < 1.0)
    np.testing.assert_array_equal(np.delete(rows, col, axis=1), np.delete(model, col, axis=1))


def test_fallback_is_visible_through_fmi(fmu):
    case = FmuCase("NMPC", params={"max_iter": 0, "timing": False}, inputs=estimate_reference_preview,
                   n_steps=4)
    rows = run_fmu(fmu, case)
    assert np.all(rows[:, output_index("stats.status")] == 1)          # iteration limit
    assert np.all(rows[:, output_index("stats.fallback")] == 2)        # no plan yet: C-PD
    np.testing.assert_array_equal(rows[:, output_index("stats.fallbacks")], [1, 2, 3, 4])
    assert np.all(np.abs(rows[:, output_index("mu.surge"):output_index("mu.pitch") + 1]) <= 1.0)


def test_preview_used_follows_preview_valid(fmu):
    rows = run_fmu(fmu, FmuCase("NMPC", params={"timing": False}, inputs=estimate_reference_preview, n_steps=12))
    np.testing.assert_array_equal(rows[:, output_index("preview_used")], [0.0] * 10 + [1.0] * 2)


def test_horizon_longer_than_the_ports_is_refused_naming_its_maximum(fmu):
    """N's maximum is the ports' horizon, declared in the model description: a larger value
    is ignored with an error and the next step is refused (Discard)."""
    from fmpy.fmi1 import FMICallException
    n_max = next(v for v in read_model_description(str(fmu)).modelVariables if v.name == "N").max
    assert int(n_max) == HORIZON_MAX
    inst = Instance(fmu, "too_long", {"N": HORIZON_MAX + 1})
    assert any(f"parameter N = {HORIZON_MAX + 1} exceeds its maximum {HORIZON_MAX}" in m for m in inst.log), inst.log
    with pytest.raises(FMICallException) as exc:     # every step is refused, nothing is Fatal
        inst.fmu.doStep(0.0, 0.1)
    assert exc.value.status == 2
    inst.close()


def test_without_a_compiler_the_fmu_warns_and_still_controls(fmu, monkeypatch, tmp_path):
    """The compiled backend's fallback reaches the master as an FMI warning, and the FMU
    solves in CasADi's virtual machine (a problem of its own, so no library built earlier
    in this process is reused)."""
    from components.control import codegen
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path / "cache"))
    case = FmuCase("NMPC", params={"timing": False, "N": 7, "terminal_radius": 0.4321},
                   inputs=estimate_reference_preview, n_steps=3)
    inst = Instance(fmu, "no_compiler", case.params, case.t0)
    assert any("virtual machine" in m and "no C compiler found" in m for m in inst.log), inst.log
    rows = run_fmu(fmu, case, inst=inst)
    assert np.all(rows[:, output_index("stats.status")] == 0)
    assert not (tmp_path / "cache").exists()


def test_a_block_of_inputs_with_a_nan_names_the_bad_one(fmu):
    from fmpy.fmi1 import FMICallException
    inst = Instance(fmu, "block_nan", {"timing": False})
    vrs = [inst.vars[n].valueReference for n in ("x_hat.x", "x_hat.depth", "x_hat.theta", "x_hat.u")]
    inst.fmu.setReal(vrs, [50.0, 8.0, float("nan"), 0.0])
    assert any("x_hat.theta" in m and "nan" in m for m in inst.log), inst.log
    assert not any("x_hat.x " in m or "x_hat.u " in m for m in inst.log), inst.log
    with pytest.raises(FMICallException) as exc:
        inst.fmu.doStep(0.0, 0.1)
    assert exc.value.status == 2 and any("refused: input x_hat.theta" in m for m in inst.log), inst.log
    inst.close()


def test_re_sent_inputs_keep_the_outputs_and_a_changed_one_recomputes():
    """A master re-sends every input before each step: the adapter keeps the outputs for the
    same block (the model is not asked again), one changed element recomputes them. On the
    slave in-process, so that the model's calls can be counted."""
    slave = slave_class(TestNmpcFmu.case)(instance_name="resend")
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    calls = []
    output = slave.model.output
    slave.model.output = lambda t, inputs: calls.append(t) or output(t, inputs)
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    outputs = real_outputs(slave)
    values = estimate_reference_preview(12, 1.2)
    slave.set_boolean([vr["preview_valid"]], [values.pop("preview_valid") == 1.0])   # a Boolean
    vrs = [vr[n] for n in values]
    slave.set_real(vrs, list(values.values()))
    first = slave.get_real(outputs)
    slave.set_real(vrs, list(values.values()))
    assert slave.get_real(outputs) == first and len(calls) == 1
    values["x_hat.x"] += 1e-3
    slave.set_real(vrs, list(values.values()))
    again = slave.get_real(outputs)
    assert len(calls) == 2 and again[output_index("mu.surge")] != first[output_index("mu.surge")]


def _count_solves(slave):
    """A list that grows by one per OCP solve of the slave's NMPC (either problem)."""
    solves = []
    for ocp in {id(o): o for o in (slave.model.ocp, slave.model._ocp_linearised)}.values():
        solve = ocp.solve
        ocp.solve = lambda *a, _solve=solve, **k: solves.append(1) or _solve(*a, **k)
    return solves


@pytest.mark.slow
@pytest.mark.parametrize("lag_steps", [0, 2])
@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi", "get-set-get", "scalar-sets", "back-and-forth"])
def test_at_most_one_solve_per_communication_point_and_set_of_inputs(order, lag_steps):
    """Whatever order a master calls get, set and step in: Gauss-Seidel (set, get, step),
    Jacobi (get, set, step), a host that reads the outputs before and after setting the inputs,
    libcosim's one value per fmi2SetReal, a host that goes back to the last step's inputs and
    forth again before stepping (an iterating master). A solve per distinct set of inputs the outputs are
    read with or a step is taken with, at most: with lag_steps = 0 the outputs read before the
    inputs are set come from the last step's inputs (a second set, a second solve: FMI's direct
    feedthrough, and what a Jacobi master applies); with the lag compensation the outputs are
    the held command and only the step solves, once."""
    slave = slave_class(TestNmpcFmu.case)(instance_name="count")
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    slave.set_integer([vr["lag_steps"]], [lag_steps])
    slave.set_boolean([vr["timing"]], [False])
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    solves = _count_solves(slave)
    outputs = real_outputs(slave)
    per_step, sets = [], []
    for k in range(4):
        values = estimate_reference_preview(k, 0.1 * k)
        assert values.pop("preview_valid") == 0.0     # the Boolean keeps its start, false
        vrs, xs = [vr[n] for n in values], list(values.values())
        previous = slave.get_real(vrs)
        seen = set()

        def get():
            seen.add(tuple(slave._input_block.tolist()))
            slave.get_real(outputs)

        def put():
            if order == "scalar-sets":
                for v, x in zip(vrs, xs):
                    slave.set_real([v], [x])
            else:
                slave.set_real(vrs, xs)

        def put_back():
            slave.set_real(vrs, previous)
        before = len(solves)
        steps = {"gauss-seidel": (put, get), "jacobi": (get, put), "get-set-get": (get, put, get),
                 "scalar-sets": (get, put), "back-and-forth": (get, put, get, put_back, get, put, get)}[order]
        for call in steps:
            call()
        seen.add(tuple(slave._input_block.tolist()))      # the step's inputs
        assert slave.do_step(0.1 * k, 0.1)
        per_step.append(len(solves) - before)
        sets.append(len(seen))
    # The lag mode's first step decides twice on one set of inputs: the plain law's command
    # for now and the command it holds for the next step (from the predicted estimate).
    extra = [1 if lag_steps and k == 0 else 0 for k in range(4)]
    assert all(n <= m + e for n, m, e in zip(per_step, sets, extra)), (per_step, sets)
    reads_first = order != "gauss-seidel"
    if lag_steps == 0:
        expected = [2 if reads_first else 1] * 4
    else:
        expected = [3 if reads_first else 2] + [1] * 3
    assert per_step == expected, per_step
