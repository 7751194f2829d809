"""FMU adapter of the feed-forward controller (:class:`components.control.ff.FeedForward`)."""
from components.control import cpd, ff
from components.control.cpd_fmu import ESTIMATE, GAINS, LAG, REFERENCE
from components.fmi.adapter import DOF_LABELS, LOAD_LABELS, LOAD_UNITS, ComponentSlave, Port
from components.fmi.table_ii import rov_from, rov_params

INPUT_NAMES = ("x_hat", "x_ref", "tau_pred", "preview_valid")


class FF(ComponentSlave):
    """C-PD with wave feed-forward, FF (paper, the law after eq. PIDcontrol): mu = mu_PD - tau_pred / tau_max."""

    FIXED_STEP = "dt"   # a discrete-time model: it steps only with its sample time

    description = "C-PD with feed-forward of the predicted wave load: mu from the estimate, the reference and the preview"
    PARAMETERS = GAINS + rov_params() + (LAG,)
    INPUTS = (
        ESTIMATE,
        REFERENCE,
        Port("tau_pred", LOAD_LABELS, LOAD_UNITS, "predicted wave load at t_k (the DSWP's row 0)"),
        Port("preview_valid", ("value",), "1", "true when the preview is valid", names=("preview_valid",),
             types="Boolean"),
    )
    OUTPUTS = (
        Port("mu", DOF_LABELS, "1", "generalised control in [-1, 1]", depends_on=INPUT_NAMES),
        Port("mu_ff", DOF_LABELS, "1", "feed-forward part -tau_pred / tau_max (0 without a valid preview)",
             depends_on=("tau_pred", "preview_valid")),
    )

    @staticmethod
    def build(p):
        return ff.FeedForward(**cpd.resolve_gains(p["gains"], p["Kp"], p["Kd"], p["Kv"]),
                              derivative=p["derivative"], dt=p["dt"],
                              params=rov_from(p), lag_steps=p["lag_steps"])
