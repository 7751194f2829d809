"""FMU adapter of the vehicle (:class:`components.vehicle.model.Vehicle`)."""
from components.fmi.adapter import (DOF_LABELS, LOAD_LABELS, LOAD_UNITS, POSE_LABELS, POSE_UNITS, STATE_LABELS,
                                    STATE_UNITS, VELOCITY_LABELS, VELOCITY_UNITS, ComponentSlave, Param, Port)
from components import limits
from components.fmi.table_ii import rov_from, rov_params
from components.vehicle import model
from components.vehicle.sensors import SIGMA_DEFAULT


class Vehicle(ComponentSlave):
    """BlueROV2 Heavy in surge, heave and pitch (paper eq. dynamic_equation, Table II): thrust
    mapping and saturation, RK4 over each step with held inputs, noisy sensors."""

    description = "BlueROV2 Heavy 3-DoF dynamics with thrusters and sensors"
    PARAMETERS = (
        Param("x0", tuple(model.X0_DEFAULT), STATE_UNITS, "initial state", STATE_LABELS),
        Param("n_substeps", 10, description="RK4 sub-steps per communication step", kind=int,
              maximum=limits.SUBSTEPS),
        Param("noise_seed", 2, description="seed of the sensor noise", kind=int),
        Param("sigma", tuple(SIGMA_DEFAULT), STATE_UNITS, "sensor noise standard deviation", STATE_LABELS),
        Param("sample_time", 0.1, "s", "interval of the sensors' noise samples (held between samples)"),
    ) + rov_params()
    INPUTS = (
        Port("mu", DOF_LABELS, "1", "generalised control in [-1, 1] (saturated)"),
        Port("tau_E", LOAD_LABELS, LOAD_UNITS, "wave load (body frame)"),
    )
    OUTPUTS = (
        Port("eta", POSE_LABELS, POSE_UNITS, "true pose at t_k", model.X0_DEFAULT[:3]),
        Port("nu", VELOCITY_LABELS, VELOCITY_UNITS, "true body velocity at t_k"),
        Port("y", STATE_LABELS, STATE_UNITS, "noisy measurement of the state at t_k", model.X0_DEFAULT),
    )

    @staticmethod
    def build(p):
        return model.Vehicle(x0=p["x0"], n_substeps=p["n_substeps"], noise_seed=p["noise_seed"],
                             sigma=p["sigma"], sample_time=p["sample_time"], params=rov_from(p))
