"""FMU adapter of the state estimator (:class:`components.estimation.ekf.EKF`)."""
import numpy as np

from components import limits
from components.estimation import ekf
from components.fmi.adapter import (DOF_LABELS, LOAD_LABELS, LOAD_UNITS, STATE_LABELS, STATE_UNITS,
                                    ComponentSlave, Param, Port)
from components.fmi.table_ii import rov_from, rov_params

VARIANCE_UNITS = ("m2", "m2", "rad2", "m2/s2", "m2/s2", "rad2/s2")
INTENSITY_UNITS = ("m2/s", "m2/s", "rad2/s", "m2/s3", "m2/s3", "rad2/s3")   # variance per second


class EKF(ComponentSlave):
    """Extended Kalman filter on [x, depth, theta, u, w, q] with the vehicle's own model
    (paper, Section "Nonlinear Model Predictive Control with Preview")."""

    description = "Extended Kalman filter of the vehicle state from the noisy measurements and the applied control"
    # A discrete-time filter: one measurement update per communication point, so a step of
    # another size would change the estimate, not just its accuracy.
    FIXED_STEP = "dt"
    PARAMETERS = (
        Param("dt", 0.1, "s", "sample time: one measurement update per step, the FMU steps only with it"),
        Param("x0", tuple(ekf.X0_DEFAULT), STATE_UNITS, "initial estimate", STATE_LABELS),
        Param("P0", tuple(ekf.P0_DEFAULT), VARIANCE_UNITS, "initial covariance (diagonal)", STATE_LABELS),
        Param("Q", tuple(ekf.Q_DEFAULT), INTENSITY_UNITS,
              "process-noise intensity (diagonal, continuous time): each prediction over a step h adds Q h "
              "to the covariance", STATE_LABELS),
        Param("R", tuple(ekf.R_DEFAULT), VARIANCE_UNITS, "measurement noise (diagonal)", STATE_LABELS),
        Param("n_substeps", 5, description="RK4 sub-steps of the prediction", kind=int, maximum=limits.SUBSTEPS),
    ) + rov_params()
    INPUTS = (
        Port("y", STATE_LABELS, STATE_UNITS, "measurement [x, depth, theta, u, w, q]", ekf.X0_DEFAULT),
        Port("mu", DOF_LABELS, "1", "applied generalised control"),
        Port("tau_E", LOAD_LABELS, LOAD_UNITS, "known (predicted) wave load; zero if not connected"),
    )
    OUTPUTS = (
        Port("x_hat", STATE_LABELS, STATE_UNITS, "posterior state estimate at t_k", ekf.X0_DEFAULT, depends_on=("y",)),
        Port("sigma", STATE_LABELS, STATE_UNITS, "posterior standard deviation at t_k",
             np.sqrt(ekf.P0_DEFAULT), depends_on=("y",)),
    )

    @staticmethod
    def build(p):
        return ekf.EKF(x0=p["x0"], P0=p["P0"], Q=p["Q"], R=p["R"], n_substeps=p["n_substeps"],
                       params=rov_from(p))
