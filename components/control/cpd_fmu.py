"""FMU adapter of the cascaded PD controller (:class:`components.control.cpd.CascadedPD`)."""
from components import limits
from components.control import cpd
from components.fmi.adapter import (DOF_LABELS, POSE_LABELS, POSE_UNITS, STATE_LABELS, STATE_UNITS,
                                    ComponentSlave, Param, Port)
from components.fmi.table_ii import rov_from, rov_params


# C-PD's parameters and inputs, shared with the feed-forward controller that contains it.
GAINS = (
    Param("gains", "custom", description="custom: Kp, Kd, Kv as given (default: the designed set); or a named "
          "set, with Kp, Kd, Kv left at their defaults: " + ", ".join(cpd.GAIN_SETS) + " (components.control.cpd)",
          choices=("custom",) + tuple(cpd.GAIN_SETS)),
    Param("Kp", cpd.KP_DEFAULT, ("1/s", "1/s", "1/s"), "position gain (velocity demand per unit error)", DOF_LABELS),
    Param("Kd", cpd.KD_DEFAULT, "1", "derivative gain (see derivative)", DOF_LABELS),
    Param("Kv", cpd.KV_DEFAULT, ("s/m", "s/m", "s/rad"), "velocity gain (mu per unit velocity error)", DOF_LABELS),
    Param("derivative", cpd.DERIVATIVE_DEFAULT, description="difference: e_k - e_{k-1}; rate: (e_k - e_{k-1}) / dt", choices=cpd.DERIVATIVES),
    Param("dt", 0.1, "s", "controller sample time"),
)
# Compensation of a known exchange lag (components.control.lag), shared by the three controllers.
LAG = Param("lag_steps", 0, description="0: off; L >= 1: compensate an estimate L steps old when the command acts "
            "(L - 1 steps late at the input, the command applied one step late; a Jacobi master: 2) by predicting it "
            "L steps with the vehicle model and the commands sent, the reference one step ahead; mu is then "
            "computed at the step before and held", kind=int, maximum=limits.LAG_STEPS)
ESTIMATE = Port("x_hat", STATE_LABELS, STATE_UNITS, "state estimate", (50.0, 8.0, 0.0, 0.0, 0.0, 0.0))
REFERENCE = Port("x_ref", POSE_LABELS, POSE_UNITS, "reference pose at t_k", (50.0, 8.0, 0.0))


class CPD(ComponentSlave):
    """Cascaded position-velocity PD controller, C-PD (paper eq. PIDcontrol)."""

    FIXED_STEP = "dt"   # a discrete-time model: it steps only with its sample time

    description = "Cascaded PD controller (C-PD): mu from the estimate and the reference"
    PARAMETERS = GAINS + rov_params() + (LAG,)
    INPUTS = (ESTIMATE, REFERENCE)
    OUTPUTS = (
        Port("mu", DOF_LABELS, "1", "generalised control in [-1, 1]", depends_on=("x_hat", "x_ref")),
    )

    @staticmethod
    def build(p):
        return cpd.CascadedPD(**cpd.resolve_gains(p["gains"], p["Kp"], p["Kd"], p["Kv"]),
                              derivative=p["derivative"], dt=p["dt"],
                              params=rov_from(p), lag_steps=p["lag_steps"])
