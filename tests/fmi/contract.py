"""The checks every FMU passes (issue: "Tests, one group per FMU"). A test module subclasses
:class:`FmuContract` with its own :class:`FmuCase`."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from components.fmi import build as fmi_build

from .harness import FmuCase, Instance, built, run_fmu, run_isolated, run_model


class FmuContract:
    case: FmuCase
    # A second parameter set, for the two-instance independence check.
    other_params: dict = {}

    @pytest.fixture(scope="class")
    @classmethod
    def fmu(cls, tmp_path_factory):
        # Project FMUs go where the master looks for them; test-support FMUs to a temp folder.
        dest = tmp_path_factory.mktemp("fmus") if cls.case.script else fmi_build.default_fmu_dir()
        return built(cls.case, dest)

    def test_validates(self, fmu):
        assert validate_fmu(str(fmu)) == []

    def test_every_variable_has_unit_and_description(self, fmu):
        from fmpy import read_model_description
        md = read_model_description(str(fmu))
        for v in md.modelVariables:
            assert v.description, f"{v.name} has no description"
            if v.type == "Real":
                assert v.unit, f"{v.name} has no unit"

    def test_matches_in_process_model(self, fmu):
        rows_fmu = run_fmu(fmu, self.case)
        rows_model, names = run_model(self.case)
        assert rows_fmu.shape == rows_model.shape
        np.testing.assert_allclose(rows_fmu, rows_model, rtol=1e-12, atol=1e-12,
                                   err_msg=f"outputs {names}")

    def test_state_restore_is_bit_identical(self, fmu):
        inst = Instance(fmu, "state", self.case.params, self.case.t0)
        n1 = self.case.n_steps // 2
        n2 = self.case.n_steps - n1
        run_fmu(fmu, self.case, 0, n1, inst)
        state = inst.fmu.getFMUstate()
        first = run_fmu(fmu, self.case, n1, n2, inst)
        inst.fmu.setFMUstate(state)
        again = run_fmu(fmu, self.case, n1, n2, inst)
        assert np.array_equal(first, again)
        # The serialised state (bytes) restores too.
        blob = inst.fmu.serializeFMUstate(state)
        inst.fmu.setFMUstate(inst.fmu.deSerializeFMUstate(blob))
        third = run_fmu(fmu, self.case, n1, n2, inst)
        assert np.array_equal(first, third)
        inst.close()

    def test_two_instances_are_independent(self, fmu):
        alone = run_fmu(fmu, self.case)
        a = Instance(fmu, "a", self.case.params, self.case.t0)
        b = Instance(fmu, "b", {**self.case.params, **self.other_params}, self.case.t0)
        rows_a = []
        for k in range(self.case.n_steps):
            rows_a.append(a.step(self.case, k))
            b.step(self.case, k)
        assert np.array_equal(np.array(rows_a), alone)
        a.close()
        b.close()

    def test_start_values_are_the_values_a_fresh_instance_reads(self, fmu):
        """A master that applies the model description's start values (FMPy's
        ``apply_default_start_values``, an SSP's defaults, libcosim's initial values) leaves
        the FMU where it was: every Real, Integer and Boolean start value is, bit for bit, what
        a fresh instance reads in Initialization Mode."""
        inst = Instance(fmu, "starts", {}, self.case.t0, initialise=False)
        read = {"Real": inst.fmu.getReal, "Integer": inst.fmu.getInteger, "Boolean": inst.fmu.getBoolean}
        checked = 0
        for v in inst.md.modelVariables:
            if v.start is None or v.type not in read or v.causality not in ("parameter", "input"):
                continue
            got = read[v.type]([v.valueReference])[0]
            if v.type == "Boolean":            # fmi2Boolean is an int
                got, declared = bool(got), v.start in (True, "true", "1")
            else:
                declared = float(v.start) if v.type == "Real" else int(v.start)
            assert repr(got) == repr(declared), f"{v.name}: declared start {v.start!r}, the FMU reads {got!r}"
            checked += 1
        assert checked > 0
        inst.fmu.exitInitializationMode()
        inst.close()

    def test_reset_returns_the_instance_to_its_state_after_instantiate(self, fmu):
        """fmi2Reset, as a master that reuses an instance for another run calls it (FMI 2.0:
        the FMU goes into the state it had after fmi2Instantiate): reset mid-run, the second
        parameter set gives what a fresh instance with it gives; reset after fmi2Terminate, the
        first run again bit for bit; and after a reset every parameter reads its start value."""
        inst = Instance(fmu, "reset", self.case.params, self.case.t0)
        first = run_fmu(fmu, self.case, inst=inst)

        def restart(params):
            inst.fmu.setupExperiment(startTime=self.case.t0)
            inst.fmu.enterInitializationMode()
            for name, value in params.items():
                inst.set(name, value)
            inst.fmu.exitInitializationMode()

        other = dataclasses.replace(self.case, params={**self.case.params, **self.other_params})
        inst.fmu.reset()                               # mid-run, without fmi2Terminate
        restart(other.params)
        np.testing.assert_array_equal(run_fmu(fmu, other, inst=inst), run_fmu(fmu, other))
        inst.fmu.terminate()
        inst.fmu.reset()
        getters = {"Real": inst.fmu.getReal, "Integer": inst.fmu.getInteger, "Boolean": inst.fmu.getBoolean,
                   "String": inst.fmu.getString}
        for name in other.params:
            v = inst.vars[name]
            got = getters[v.type]([v.valueReference])[0]
            start = {"Real": float, "Integer": int, "String": str}.get(v.type, lambda x: x in (True, "true"))(v.start)
            got = got.decode() if isinstance(got, bytes) else got
            assert got == start, f"{name} reads {got!r} after fmi2Reset, its start value is {start!r}"
        restart(self.case.params)
        np.testing.assert_array_equal(run_fmu(fmu, self.case, inst=inst), first)
        inst.close()

    def test_runs_where_project_is_not_importable(self, fmu, tmp_path):
        n = min(5, self.case.n_steps)
        result = run_isolated(fmu, self.case, n, tmp_path)
        assert "error" not in result, result.get("error")
        np.testing.assert_array_equal(np.array(result["rows"]), run_fmu(fmu, self.case, 0, n))

    # ---- what a foreign master relies on (libcosim, a C host, FMPy's simulate) ----------
    def test_initialization_mode_outputs_equal_the_outputs_after_it(self, fmu):
        """A master that reads outputs during Initialization Mode (libcosim does) sees the
        model's initial outputs, computed from the parameters and inputs set so far."""
        inst = Instance(fmu, "init", self.case.params, self.case.t0, initialise=False)
        for name, value in self.case.inputs(0, self.case.t0).items():
            inst.set(name, value)
        during = inst.get_outputs()
        inst.fmu.exitInitializationMode()
        after = inst.get_outputs()
        np.testing.assert_array_equal(during, after)
        np.testing.assert_array_equal(after, run_fmu(fmu, self.case, 0, 1)[0])
        inst.close()

    def test_default_experiment_runs_in_fmpy_simulate(self, fmu):
        """``fmpy simulate X.fmu`` with no options: the DefaultExperiment's step and stop."""
        from fmpy import read_model_description, simulate_fmu
        md = read_model_description(str(fmu))
        de = md.defaultExperiment
        assert de is not None and de.stepSize is not None and de.stopTime is not None
        result = simulate_fmu(str(fmu))
        assert result["time"][-1] == pytest.approx(float(de.stopTime))
        assert np.diff(result["time"]) == pytest.approx(float(de.stepSize))

    def test_step_size_flag_tells_the_truth(self, fmu):
        from fmpy import read_model_description
        from fmpy.fmi1 import FMICallException
        variable = read_model_description(str(fmu)).coSimulation.canHandleVariableCommunicationStepSize
        inst = Instance(fmu, "half", self.case.params, self.case.t0)
        for name, value in self.case.inputs(0, self.case.t0).items():
            inst.set(name, value)
        h = self.case.h / 2
        if variable:
            inst.fmu.doStep(self.case.t0, h)
            inst.fmu.doStep(self.case.t0 + h, h)
        else:
            with pytest.raises(FMICallException) as exc:
                inst.fmu.doStep(self.case.t0, h)
            assert exc.value.status == 2   # Discard: the instance is intact
            assert any("step size" in m for m in inst.log), inst.log
            inst.fmu.doStep(self.case.t0, self.case.h)
        inst.close()

    def test_a_fixed_parameter_set_after_initialisation_is_refused(self, fmu):
        """Ignored, logged, and the next step refused with Discard (once): the master sees
        the refusal as every other bad value."""
        from fmpy.fmi1 import FMICallException
        inst = Instance(fmu, "late", self.case.params, self.case.t0)
        real = next(v for v in inst.md.modelVariables if v.causality == "parameter" and v.type == "Real")
        before = inst.fmu.getReal([real.valueReference])
        inst.fmu.setReal([real.valueReference], [before[0] + 1.0])
        assert inst.fmu.getReal([real.valueReference]) == before
        assert any(f"{real.name} is fixed" in m for m in inst.log), inst.log
        with pytest.raises(FMICallException) as exc:
            inst.fmu.doStep(self.case.t0, self.case.h)
        assert exc.value.status == 2 and any("refused" in m and f"{real.name} is fixed" in m for m in inst.log)
        inst.fmu.doStep(self.case.t0, self.case.h)          # the value was ignored: the FMU goes on
        inst.close()

    def test_a_parameter_beyond_its_declared_maximum_is_refused(self, fmu):
        """Every bounded parameter (components/limits.py) declares its max; a host that sets
        more gets an error naming it, the value ignored and the first step refused, before
        the model is built (no allocation of that size, no hang)."""
        from fmpy import read_model_description
        from fmpy.fmi1 import FMICallException
        bounded = [v for v in read_model_description(str(fmu)).modelVariables
                   if v.causality == "parameter" and v.max is not None]
        if not bounded:
            pytest.skip(f"{fmu.name} has no bounded parameter")
        v = bounded[0]
        too_big = int(v.max) + 1 if v.type == "Integer" else float(v.max) * 2
        inst = Instance(fmu, "big", {**self.case.params, v.name: too_big}, self.case.t0)
        assert any(f"parameter {v.name} = {too_big!r} exceeds its maximum" in m for m in inst.log), inst.log
        with pytest.raises(FMICallException) as exc:
            inst.fmu.doStep(self.case.t0, self.case.h)
        assert exc.value.status == 2
        inst.close()

    def test_a_nan_input_refuses_the_step_and_the_instance_still_answers(self, fmu):
        from fmpy.fmi1 import FMICallException
        inst = Instance(fmu, "nan", self.case.params, self.case.t0)
        inputs = [v for v in inst.md.modelVariables if v.causality == "input" and v.type == "Real"]
        if not inputs:
            pytest.skip(f"{fmu.name} has no Real input")
        state = inst.fmu.getFMUstate()
        inst.fmu.setReal([inputs[0].valueReference], [float("nan")])
        with pytest.raises(FMICallException) as exc:
            inst.fmu.doStep(self.case.t0, self.case.h)
        assert exc.value.status == 2
        assert any(inputs[0].name in m for m in inst.log), inst.log
        inst.get_outputs()
        inst.fmu.setFMUstate(state)          # the state saved before the error recovers the run
        np.testing.assert_array_equal(run_fmu(fmu, self.case, 0, 2, inst), run_fmu(fmu, self.case, 0, 2))
        inst.close()
