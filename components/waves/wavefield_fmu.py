"""FMU adapter of the true sea (:class:`components.waves.field.WaveField`)."""
from components import limits
from components.fmi.adapter import (LOAD_LABELS, LOAD_UNITS, POSE_LABELS, POSE_UNITS, VELOCITY_LABELS,
                                    VELOCITY_UNITS, ComponentSlave, Param, Port)
from components.fmi.table_ii import physics_from, physics_params, rov_from, rov_params
from components.waves import field, measured, record, spectrum, tables


class WaveField(ComponentSlave):
    """Uni-directional irregular sea (paper eqs. WaveEquation, dispersion, ParticleVelocityX/Z,
    wave_forces): the elevation at the buoy and the true wave load at the vehicle's true pose."""

    description = "Irregular sea: zeta at the buoy and the wave load tau_E on the vehicle"
    PARAMETERS = (
        Param("sea_state", "W1", description="W1, W2, W3 (measured buoy spectra, Table I), JONSWAP, spectrum "
              "(a measured spectrum, parameter spectrum) or record (the sea fitted to a buoy record, "
              "parameter record_sea)", choices=field.SEA_STATES),
        Param("wave_seed", 1, description="seed of the random component phases", kind=int),
        Param("water_depth", 54.0, "m", "water depth d"),
        Param("n_components", 0, description="0: the measured bins as they are; >= 2: resampled to this many", kind=int,
              maximum=limits.WAVE_COMPONENTS),
        Param("second_order", True, description="include the second-order terms of eqs. WaveEquation, ParticleVelocityX/Z", kind=bool),
        Param("n_strips", 8, description="hull strips for the pitch moment M_E", kind=int, maximum=limits.STRIPS),
        Param("buoy_x", 0.0, "m", "x of the wave buoy"),
        Param("Hs", 2.78, "m", "JONSWAP significant wave height (sea_state = JONSWAP only)"),
        Param("Tp", 7.1, "s", "JONSWAP peak period (sea_state = JONSWAP only)"),
        Param("gamma", 3.3, "1", "JONSWAP peak enhancement (sea_state = JONSWAP only)"),
        Param("frequency_spacing", "uniform", description="uniform, geometric or random frequencies where they are generated (JONSWAP, resampling)", choices=spectrum.SPACINGS),
        Param("scale_to_Hs", False, description="scale the sea so that 4 sqrt(m0) equals Table I's Hs (W1-W3) or the JONSWAP Hs", kind=bool),
        Param("spectrum", "", description=f"sea_state = spectrum: the bins 'f S; f S; ...' (f in Hz, S in "
              f"m^2/Hz; {measured.MIN_BINS} to {measured.SPECTRUM_BINS_MAX} bins)", kind=str),
        Param("record_sea", "", description=f"sea_state = record: the components at the buoy, a cos(phase - 2 pi f t), "
              f"as 'f a phase; ...' (Hz, m, rad; 1 to {record.COMPONENTS_MAX} components)", kind=str),
    ) + physics_params() + rov_params()
    INPUTS = (
        Port("eta", POSE_LABELS, POSE_UNITS, "true vehicle pose [x, depth, theta]", (50.0, 8.0, 0.0)),
        Port("nu", VELOCITY_LABELS, VELOCITY_UNITS, "true body velocity [u, w, q]"),
    )
    OUTPUTS = (
        Port("zeta_buoy", ("value",), "m", "surface elevation at the buoy"),
        Port("tau_E", LOAD_LABELS, LOAD_UNITS, "wave load on the vehicle (body frame)", depends_on=("eta", "nu")),
        Port("zeta_vehicle", ("value",), "m", "surface elevation above the vehicle", depends_on=("eta",)),
        Port("v_p", ("u", "w"), "m/s", "particle velocity at the vehicle, wave frame (w up)", depends_on=("eta",)),
    )

    @staticmethod
    def build(p):
        return field.WaveField(
            sea_state=p["sea_state"], wave_seed=p["wave_seed"], water_depth=p["water_depth"],
            n_components=p["n_components"], second_order=p["second_order"], n_strips=p["n_strips"],
            buoy_x=p["buoy_x"], **physics_from(p),
            Hs=p["Hs"], Tp=p["Tp"], gamma=p["gamma"], frequency_spacing=p["frequency_spacing"],
            scale_to_Hs=p["scale_to_Hs"], params=rov_from(p),
            measured_spectrum=tables.decode(p["spectrum"], 2, "spectrum", measured.SPECTRUM_BINS_MAX),
            record_components=tables.decode(p["record_sea"], 3, "record_sea", record.COMPONENTS_MAX))
