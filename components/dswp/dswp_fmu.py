"""FMU adapter of the DSWP wave predictor (:class:`components.dswp.predictor.DSWP`)."""
from components import limits
from components.dswp import predictor, window
from components.fmi.adapter import (HORIZON_MAX, LOAD_JACOBIAN_LABELS, LOAD_JACOBIAN_UNITS, LOAD_LABELS,
                                    LOAD_UNITS, STATE_LABELS, STATE_UNITS, ComponentSlave, Param, Port,
                                    horizon_port)
from components.fmi.table_ii import physics_from, physics_params, rov_from, rov_params

FEEDTHROUGH = ("zeta_buoy", "x_hat")


class DSWP(ComponentSlave):
    """Deterministic Sea Wave Prediction (paper, Section "Disturbance Preview Predictor", eq.
    dswp_time_period): the wave load and elevation predicted at the estimated vehicle position
    over HORIZON_MAX steps (rows beyond N are zero) and the predictable window."""

    FIXED_STEP = "dt"   # a discrete-time model: it steps only with its sample time

    description = "DSWP predictor: wave load tau_E and elevation at the vehicle over a horizon, from the buoy record"
    PARAMETERS = (
        Param("record_length", predictor.RECORD_LENGTH_DEFAULT, "s", "length T_M of the buoy record",
              maximum=limits.RECORD_LENGTH),
        Param("dt", 0.1, "s", "sample time of the record and of the horizon"),
        Param("update_interval", 1, description="steps between two estimates of the spectrum", kind=int,
              maximum=limits.UPDATE_INTERVAL),
        Param("estimator", "ls", description="ls: least-squares fit; fft: the paper's plain FFT", choices=predictor.ESTIMATORS),
        Param("oversampling", 2, description="least-squares frequency grid: this many times finer than the FFT's", kind=int,
              maximum=limits.OVERSAMPLING),
        Param("ridge", 1e-3, "1", "least-squares ridge, relative to the diagonal of the normal equations"),
        Param("f_min", predictor.F_MIN_DEFAULT, "Hz", "frequency threshold: lowest component"),
        Param("f_max", predictor.F_MAX_DEFAULT, "Hz", "frequency threshold: highest component"),
        Param("amplitude_threshold", predictor.AMPLITUDE_THRESHOLD_DEFAULT, "1",
              "amplitude threshold, relative to the largest component"),
        Param("dispersion", "finite", description="finite: omega^2 = g k tanh kd; deep: k = omega^2 / g", choices=window.DISPERSIONS),
        Param("window_velocity", "group", description="speed bounding the predictable window: group or phase", choices=window.VELOCITIES),
        Param("N", predictor.N_DEFAULT, description=f"horizon steps predicted (<= {HORIZON_MAX})", kind=int,
              maximum=HORIZON_MAX),
        Param("buoy_x", 0.0, "m", "x of the wave buoy"),
        Param("water_depth", 54.0, "m", "water depth d"),
        Param("noise_std", 0.0, "m", "standard deviation of the buoy measurement noise"),
        Param("noise_seed", 0, description="seed of the buoy measurement noise", kind=int),
        Param("second_order", False, description="add the second-order terms to the reconstructed sea", kind=bool),
        Param("n_strips", 8, description="hull strips for the pitch moment M_E", kind=int, maximum=limits.STRIPS),
        Param("preview_from", "record", choices=predictor.PREVIEW_FROM,
              description="predictions from the full record on (record) or from mission_start on, "
                          "the paper's (mission)"),
        Param("mission_start", predictor.MISSION_START_DEFAULT, "s",
              "time the mission starts (predictions start there with preview_from = mission)"),
    ) + physics_params() + rov_params()
    INPUTS = (
        Port("zeta_buoy", ("value",), "m", "surface elevation at the buoy at t_k"),
        Port("x_hat", STATE_LABELS, STATE_UNITS, "state estimate", (50.0, 8.0, 0.0, 0.0, 0.0, 0.0)),
    )
    OUTPUTS = (
        horizon_port("tau_pred", "tau_pred", HORIZON_MAX, LOAD_LABELS, LOAD_UNITS,
                     "predicted wave load at t_k + j dt (row j), pose held at the estimate", FEEDTHROUGH),
        horizon_port("dtau_dnu", "dtau_dnu", HORIZON_MAX, LOAD_JACOBIAN_LABELS, LOAD_JACOBIAN_UNITS,
                     "d tau_pred / d nu at t_k + j dt (row j): the load's change with the vehicle's "
                     "velocity (relative physics terms; zero with the paper's)", FEEDTHROUGH),
        horizon_port("zeta_pred", "zeta_pred", HORIZON_MAX, ("value",), "m",
                     "predicted surface elevation above the vehicle at t_k + j dt (row j)", FEEDTHROUGH),
        Port("v_p_pred", ("u", "w"), "m/s", "predicted particle velocity at the vehicle now, wave frame (w up)",
             depends_on=FEEDTHROUGH),
        Port("window_start", ("value",), "s", "start of the predictable window, relative to t_k",
             depends_on=FEEDTHROUGH, names=("window_start",)),
        Port("window_end", ("value",), "s", "end of the predictable window, relative to t_k",
             depends_on=FEEDTHROUGH, names=("window_end",)),
        Port("preview_valid", ("value",), "1", "true when the record is full and [0, N dt] lies in the window",
             depends_on=FEEDTHROUGH, names=("preview_valid",), types="Boolean"),
        Port("record_fill", ("value",), "1", "fraction of the buoy record filled", names=("record_fill",)),
    )

    @staticmethod
    def build(p):
        return predictor.DSWP(
            record_length=p["record_length"], dt=p["dt"], update_interval=p["update_interval"],
            estimator=p["estimator"], oversampling=p["oversampling"], ridge=p["ridge"],
            f_min=p["f_min"], f_max=p["f_max"], amplitude_threshold=p["amplitude_threshold"],
            dispersion=p["dispersion"], window_velocity=p["window_velocity"], N=p["N"],
            max_horizon=HORIZON_MAX, buoy_x=p["buoy_x"], water_depth=p["water_depth"],
            noise_std=p["noise_std"], noise_seed=p["noise_seed"], second_order=p["second_order"],
            n_strips=p["n_strips"], preview_from=p["preview_from"], mission_start=p["mission_start"],
            params=rov_from(p), **physics_from(p))
