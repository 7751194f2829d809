"""C-PD FMU group: the FMU contract on an estimate closing in on the reference."""
import numpy as np

from .contract import FmuContract
from .harness import FmuCase


def estimate_and_reference(k, t):
    return {"x_hat.x": 49.0 + 0.05 * k, "x_hat.depth": 8.5 - 0.02 * k, "x_hat.theta": 0.1 * np.sin(0.4 * k),
            "x_hat.u": 0.05, "x_hat.w": -0.02, "x_hat.q": 0.01,
            "x_ref.x": 50.0 + 0.01 * k, "x_ref.depth": 8.0, "x_ref.theta": 0.0}


class TestCpdFmu(FmuContract):
    case = FmuCase("CPD", inputs=estimate_and_reference, n_steps=30)
    other_params = {"Kp.surge": 1.2, "derivative": "rate"}


class TestCpdFmuLagCompensated(FmuContract):
    """The same contract with the Jacobi lag compensation on (components.control.lag): the
    held command, the command history and the previous estimate are FMU state too."""
    case = FmuCase("CPD", params={"lag_steps": 2}, inputs=estimate_and_reference, n_steps=30)
    other_params = {"lag_steps": 1}


def test_a_master_that_accumulates_time_completes_with_the_exact_runs_outputs(tmp_path_factory):
    """t += 0.1 a hundred times is 9.99999999999998 s: every step is accepted (within rounding
    of dt), the outputs are those of a master stepping at k dt exactly, and the 1.95e-14 s
    left to reach 10 s is a no-op (outputs held, said at info level). A step off dt by more
    than the rounding is still refused."""
    import pytest
    from fmpy.fmi1 import FMICallException

    from .harness import Instance, built

    case = TestCpdFmu.case
    fmu = built(case, tmp_path_factory.mktemp("cpd"))
    exact, accumulating = Instance(fmu, "exact", {}), Instance(fmu, "accumulating", {})
    t = 0.0
    for k in range(100):
        for inst in (exact, accumulating):
            for name, value in estimate_and_reference(k, 0.1 * k).items():
                inst.set(name, value)
        np.testing.assert_array_equal(accumulating.get_outputs(), exact.get_outputs())
        exact.fmu.doStep(round(0.1 * k, 12), 0.1)
        accumulating.fmu.doStep(t, 0.1)
        t += 0.1
    assert 0.0 < 10.0 - t < 1e-13
    held = accumulating.get_outputs()
    accumulating.fmu.doStep(t, 10.0 - t)
    np.testing.assert_array_equal(accumulating.get_outputs(), held)
    assert any("no-op" in m and "outputs held" in m for m in accumulating.log), accumulating.log
    assert not any("refused" in m for m in accumulating.log), accumulating.log
    with pytest.raises(FMICallException):
        exact.fmu.doStep(10.0, 0.1 * (1 + 1e-8))
    # (one logger per loaded library in pythonfmu: the instances' messages may share a log)
    assert any("exact: step from t = 10 s refused: step size" in m for m in exact.log + accumulating.log)
    exact.close()
    accumulating.close()
