"""The adapter's block exchange (one fmi2SetReal / fmi2GetReal of many values, the path the
master takes) against the same FMU driven one value per call: the same outputs bit for bit,
and the same refusals, also when a non-finite input arrives and goes."""
import math

import numpy as np
import pytest
from pythonfmu.enums import Fmi2Causality

from orchestrator.inprocess import slave_class


def _instance(model: str, name: str):
    slave = slave_class(model)(instance_name=name)
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    ins = [v.value_reference for v in slave.vars.values() if v.causality == Fmi2Causality.input]
    outs = [v.value_reference for v in slave.vars.values() if v.causality == Fmi2Causality.output]
    return slave, ins, outs


def _inputs(k: int, start: list) -> list:
    """Inputs that change every step (a slow drift on the start values), one NaN at k = 5
    (the step is refused, then retaken with the value finite) and the same block re-sent
    at k = 8 (no change)."""
    if k == 8:
        k = 7
    values = [s + 0.01 * math.sin(0.7 * k + i) for i, s in enumerate(start)]
    if k == 5:
        values[len(values) // 2] = math.nan
    return values


@pytest.mark.parametrize("model", ["EKF", "Vehicle", "CPD"])
def test_block_exchange_equals_value_by_value(model):
    block, ins, outs = _instance(model, "block")
    single, _, _ = _instance(model, "single")
    start = block.get_real(ins)
    assert start == [single.get_real([vr])[0] for vr in ins]
    t, refused = 0.0, []
    for k in range(12):
        values = _inputs(k, start)
        block.set_real(ins, values)
        for vr, x in zip(ins, values):
            single.set_real([vr], [x])
        got_block = block.get_real(outs)
        got_single = [single.get_real([vr])[0] for vr in outs]
        np.testing.assert_array_equal(got_block, got_single)
        assert block.get_real(ins) == pytest.approx(values, nan_ok=True)
        ok_block, ok_single = block.do_step(t, 0.1), single.do_step(t, 0.1)
        assert ok_block == ok_single
        if not ok_block:                     # refused: retake the step with finite inputs
            refused.append(k)
            values = _inputs(k + 1, start)
            block.set_real(ins, values)
            for vr, x in zip(ins, values):
                single.set_real([vr], [x])
            np.testing.assert_array_equal(block.get_real(outs), [single.get_real([vr])[0] for vr in outs])
            assert block.do_step(t, 0.1) and single.do_step(t, 0.1)
        t += 0.1
    assert refused == [5]                    # the NaN, and only it
    assert any("non-finite" in m.msg for m in block.log_queue)


def test_a_restored_state_with_a_non_finite_input_is_refused_again():
    slave, ins, outs = _instance("EKF", "restore")
    values = slave.get_real(ins)
    bad = list(values)
    bad[0] = math.inf
    slave.set_real(ins, bad)
    state = slave._get_fmu_state()
    slave.set_real(ins, values)
    assert slave.do_step(0.0, 0.1)            # finite again: the step is taken
    slave._set_fmu_state(state)               # back to t = 0 with the infinite input
    assert not slave.do_step(0.0, 0.1)
    assert math.isnan(slave.get_real(outs)[0])
