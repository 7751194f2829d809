"""DSWP FMU group: the FMU contract on a short record (it fills within the case, so the
prediction, the window and the stored components are all exercised)."""
import numpy as np

from .contract import FmuContract
from .harness import FmuCase


def buoy_and_estimate(k, t):
    zeta = 0.8 * np.cos(2 * np.pi * 0.5 * t - 0.3) + 0.3 * np.cos(2 * np.pi * 1.0 * t + 1.1)
    return {"zeta_buoy.value": zeta, "x_hat.x": 50.0 + 0.01 * k, "x_hat.depth": 3.0 - 0.01 * k,
            "x_hat.theta": 0.02 * np.sin(0.3 * k), "x_hat.u": 0.1, "x_hat.w": -0.05, "x_hat.q": 0.01}


SHORT = {"record_length": 2.0, "f_min": 0.4, "f_max": 1.0, "buoy_x": 48.5, "N": 5}  # valid after 2 s


class TestDswpFmu(FmuContract):
    # The relative Munk term: dtau_dnu is not zero, through FMI too.
    case = FmuCase("DSWP", params={**SHORT, "munk": "relative"}, inputs=buoy_and_estimate, n_steps=30, t0=10.0)
    other_params = {"estimator": "fft", "update_interval": 4, "noise_std": 0.01}


class TestDswpFftFmu(FmuContract):
    case = FmuCase("DSWP", params={**SHORT, "estimator": "fft", "update_interval": 3, "noise_std": 0.02,
                                   "noise_seed": 7, "drag": "relative"}, inputs=buoy_and_estimate,
                   n_steps=30)
    other_params = {"estimator": "ls"}


def test_one_prediction_per_communication_point_and_set_of_inputs():
    """The prediction (the model's outputs) is computed once per set of inputs at a
    communication point: the outputs read in Initialization Mode serve after it too; a
    Gauss-Seidel or Jacobi master makes one per step, a host that reads before and after
    setting the inputs two (two sets), and so does one that goes back to the last step's
    inputs and forth again before stepping; re-reading costs none."""
    from .harness import real_outputs, slave_class

    case = TestDswpFmu.case
    slave = slave_class(case)(instance_name="count")
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    for name, value in SHORT.items():
        (slave.set_integer if name == "N" else slave.set_real)([vr[name]], [value])
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    outputs = real_outputs(slave)
    values = buoy_and_estimate(0, 0.0)
    slave.set_real([vr[n] for n in values], list(values.values()))
    slave.get_real(outputs)
    calls = []
    output = slave.model.output
    slave.model.output = lambda t, inputs: calls.append(t) or output(t, inputs)
    slave.exit_initialization_mode()
    slave.get_real(outputs)
    assert calls == []
    t = 0.0
    for order, per_step in (("gauss-seidel", 1), ("jacobi", 1), ("get-set-get", 2), ("back-and-forth", 2)):
        for _ in range(3):
            k = int(round(t / 0.1)) + 1
            values = buoy_and_estimate(k, t + 0.1)
            assert slave.do_step(t, 0.1)
            t += 0.1
            before = len(calls)
            previous = slave.get_real([vr[n] for n in values])

            def put():
                slave.set_real([vr[n] for n in values], list(values.values()))

            def put_back():
                slave.set_real([vr[n] for n in values], previous)

            def get():
                slave.get_real(outputs)
                slave.get_real(outputs)    # a second read of the same outputs costs none
            steps = {"gauss-seidel": (put, get), "jacobi": (get, put), "get-set-get": (get, put, get),
                     "back-and-forth": (get, put, get, put_back, get, put, get)}[order]
            for call in steps:
                call()
            assert len(calls) - before == per_step, (order, calls)
