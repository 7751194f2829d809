"""FMU adapter of the NMPC with disturbance preview (:class:`components.control.nmpc.NMPC`)."""
from components import limits
from components.control import nmpc, nmpc_ocp
from components.control.cpd_fmu import LAG
from components.fmi.adapter import (DOF_LABELS, HORIZON_MAX, LOAD_JACOBIAN_LABELS, LOAD_JACOBIAN_UNITS, LOAD_LABELS,
                                    LOAD_UNITS, POSE_LABELS, POSE_UNITS, STATE_LABELS, STATE_UNITS, ComponentSlave,
                                    Param, Port, horizon_port)
from components.fmi.table_ii import rov_from, rov_params

INPUT_NAMES = ("x_hat", "x_ref_horizon", "tau_pred", "dtau_dnu", "preview_valid")


def _default(value, unset):
    """FMI parameters have no 'unset': ``unset`` (-1 or 0) selects the solver's default."""
    return None if value == unset else value


class NMPC(ComponentSlave):
    """NMPC with wave-disturbance preview (paper, Section "NMPC Formulation": eq. nmpc_ode, the cost,
    direct multiple shooting, IPOPT)."""

    FIXED_STEP = "dt"   # a discrete-time model: it steps only with its sample time

    description = "NMPC with disturbance preview: mu from the estimate, the reference horizon and the predicted wave load"
    PARAMETERS = (
        Param("N", 20, description=f"horizon steps (<= {HORIZON_MAX})", kind=int, maximum=HORIZON_MAX),
        Param("dt", 0.1, "s", "controller sample time and shooting interval"),
        Param("Q", nmpc.PAPER_WEIGHTS["Q"], "1", "stage weight on the pose error (per m^2, m^2, rad^2)", POSE_LABELS),
        Param("P", nmpc.PAPER_WEIGHTS["P"], "1", "terminal weight on the pose error (per m^2, m^2, rad^2)", POSE_LABELS),
        Param("R", nmpc.PAPER_WEIGHTS["R"], "1", "weight on mu", DOF_LABELS),
        Param("R_delta", nmpc.PAPER_WEIGHTS["R_delta"], "1", "weight on the change of mu between steps", DOF_LABELS),
        Param("terminal", "soft", description="terminal set: soft (exact penalty) or hard", choices=nmpc_ocp.TERMINALS),
        Param("terminal_radius", 0.5, "m", "radius of the terminal disc about the reference position"),
        Param("terminal_weight", 1.0e3, "1", "penalty on the terminal slack (per m^2), soft terminal set"),
        Param("solver", "ipopt", description="ipopt (the paper's), sqpmethod, rti (real-time iteration) or sqp "
              "(converged; rti and sqp: Gauss-Newton, condensed QPs by DAQP)", choices=nmpc_ocp.SOLVERS),
        Param("qp_solver", "qrqp", description="QP solver of sqpmethod", choices=nmpc_ocp.QP_SOLVERS),
        Param("hessian", "auto", description="exact, gauss-newton, or auto (the solver's default)",
              choices=nmpc_ocp.HESSIANS + ("auto",)),
        Param("max_iter", -1, description="solver iteration limit; -1: the solver's default", kind=int,
              maximum=limits.MAX_ITER),
        Param("tol", 0.0, "1", "solver tolerance (sqpmethod: primal); 0: the solver's default"),
        Param("tol_du", 0.0, "1", "sqpmethod stationarity tolerance; 0: the solver's default"),
        Param("n_substeps", 1, description="RK4 sub-steps per shooting interval", kind=int,
              maximum=limits.NMPC_SUBSTEPS),
        Param("codegen", True, description="evaluate the NLP as compiled C (a disk cache; without a C compiler: "
              "CasADi's virtual machine, with a warning)", kind=bool),
        Param("use_preview", True, description="use tau_pred when preview_valid (false: zero load)", kind=bool),
        Param("load_velocity", "linearised", description="linearised: stage k's load tau_pred[k] + dtau_dnu[k] "
              "(nu_k - nu_hat) on the plan's velocity; held: tau_pred[k] as given", choices=nmpc.LOAD_VELOCITY),
        Param("time_limit", 0.0, "s", "solve wall-time limit; 0: none"),
        Param("time_limit_action", "count", description="count: only count overruns; fallback: treat as failed",
              choices=nmpc.TIME_LIMIT_ACTIONS),
        Param("pitch_max", 0.0, "rad", "state set: |theta| <= pitch_max, a soft bound (exact penalty); 0: none"),
        Param("pitch_rate_max", 0.0, "rad/s", "state set: |q| <= pitch_rate_max, a soft bound; 0: none"),
        Param("soft_weight", 1.0e3, "1", "penalty per unit of state-set violation (per rad, rad/s and stage)"),
        Param("line_search", False, description="rti: halve each step until the merit function decreases; "
              "no decrease at 1/128 of it: a failed solve", kind=bool),
        Param("timing", True, description="report solve wall times (false: stats.solve_time = 0)", kind=bool),
    ) + rov_params() + (LAG,)
    INPUTS = (
        Port("x_hat", STATE_LABELS, STATE_UNITS, "state estimate", (50.0, 8.0, 0.0, 0.0, 0.0, 0.0)),
        horizon_port("x_ref_horizon", "x_ref_horizon", HORIZON_MAX, POSE_LABELS, POSE_UNITS,
                     "reference pose at t_k + j dt (row j)", start=(50.0, 8.0, 0.0)),
        horizon_port("tau_pred", "tau_pred", HORIZON_MAX, LOAD_LABELS, LOAD_UNITS,
                     "predicted wave load at t_k + j dt (row j)"),
        horizon_port("dtau_dnu", "dtau_dnu", HORIZON_MAX, LOAD_JACOBIAN_LABELS, LOAD_JACOBIAN_UNITS,
                     "d tau_pred / d nu at t_k + j dt (row j), the load's change with the vehicle's velocity"),
        Port("preview_valid", ("value",), "1", "true when tau_pred is valid over the horizon",
             names=("preview_valid",), types="Boolean"),
    )
    OUTPUTS = (
        Port("mu", DOF_LABELS, "1", "generalised control in [-1, 1]", depends_on=INPUT_NAMES),
        Port("eta_end", POSE_LABELS, POSE_UNITS, "predicted pose at the horizon's end", (50.0, 8.0, 0.0),
             depends_on=INPUT_NAMES),
        Port("preview_used", ("value",), "1", "true when the solve used the preview", names=("preview_used",),
             depends_on=INPUT_NAMES, types="Boolean"),
        # the solve time a Real, the counts and codes Integers
        Port("stats", nmpc.STATS_LABELS, ("s", "1", "1", "1", "1", "1"),
             "solver statistics: solve wall time, iterations, status (0 solved, 1 iteration limit, 2 infeasible, "
             "3 failure, 4 time limit), fallback (0 none, 1 shifted plan, 2 C-PD), fallback and overrun counts",
             depends_on=INPUT_NAMES, types=("Real",) + ("Integer",) * (len(nmpc.STATS_LABELS) - 1)),
    )

    @staticmethod
    def build(p):
        return nmpc.NMPC(
            N=p["N"], dt=p["dt"], Q=p["Q"], P=p["P"], R=p["R"], R_delta=p["R_delta"],
            terminal=p["terminal"], terminal_radius=p["terminal_radius"], terminal_weight=p["terminal_weight"],
            solver=p["solver"], qp_solver=p["qp_solver"], hessian=_default(p["hessian"], "auto"),
            max_iter=_default(p["max_iter"], -1), tol=_default(p["tol"], 0.0), tol_du=_default(p["tol_du"], 0.0),
            n_substeps=p["n_substeps"], codegen=p["codegen"], use_preview=p["use_preview"], time_limit=p["time_limit"],
            time_limit_action=p["time_limit_action"], timing=p["timing"], max_horizon=HORIZON_MAX,
            params=rov_from(p), lag_steps=p["lag_steps"], load_velocity=p["load_velocity"],
            pitch_max=p["pitch_max"], pitch_rate_max=p["pitch_rate_max"], soft_weight=p["soft_weight"],
            line_search=p["line_search"])
