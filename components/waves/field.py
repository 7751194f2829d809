"""The true sea: a ``Component`` giving the buoy elevation and the wave load on the vehicle.

The sea is a random-phase realisation (``WaveComponents.from_spectrum``) of a measured buoy
spectrum (cases W1, W2, W3 of the paper's Table I, or one read from a file:
``components.waves.measured``) or of a JONSWAP spectrum, on water of depth d (the paper:
54 m); or the linear sea fitted to a measured elevation record at the buoy
(``components.waves.record``), propagated from the buoy with the dispersion relation. Its outputs are eq. `WaveEquation` at the buoy and at the
vehicle, eqs. `ParticleVelocityX/Z` at the vehicle, and eq. `wave_forces` at the true pose
(``components.waves.loads`` documents the load conventions).

Ports (a contract with the FMU adapter; element order matters):
  inputs : "eta" = [x, depth, theta] true pose (depth positive down, theta nose-up),
           "nu"  = [u, w, q] true body velocity (used by the relative terms of ``physics``;
           validated whenever given)
  outputs: "zeta_buoy" = [zeta(buoy_x, t)], "tau_E" = [X_E, Z_E, M_E],
           "zeta_vehicle" = [zeta(x, t)], "v_p" = [u_p, w_p] wave-frame particle velocity
           at the vehicle centre (w_p positive up)

The field is a pure function of time: no hidden state, ``advance`` only validates.

Above the surface (depth < 0, a breach): the load model ends there, so ``advance`` refuses
the step (ValueError, Discard in the FMU), while ``output`` returns tau_E = 0 (out of the
water) and the elevations, so that a master can record the point of the breach and end the
run there as an outcome (``orchestrator.outcome``).
"""
from __future__ import annotations

from typing import Dict, Mapping

import numpy as np

from .. import checks, limits
from ..component import Component
from ..parameters import TABLE_II, BlueROV2
from . import dispersion, loads, measured, record, spectrum
from .kinematics import WaveComponents
from .physics import Physics, from_flags, resolve

# "spectrum": a measured spectrum given as (f, S); "record": the components fitted to a
# measured elevation record, given at the buoy as (f, a, phase).
SEA_STATES = spectrum.BUOY_CASES + ("JONSWAP", "spectrum", "record")

# JONSWAP with n_components = 0: this many uniformly spaced frequencies over
# [JONSWAP_F_RANGE[0] f_p, JONSWAP_F_RANGE[1] f_p], which hold all but ~0.5 % of m0.
JONSWAP_N_DEFAULT = 100
JONSWAP_F_RANGE = (0.5, 4.0)


class WaveField(Component):
    """Uni-directional irregular sea on finite depth (see the module docstring).

    sea_state: "W1" | "W2" | "W3" (measured buoy spectra), "JONSWAP" (needs Hs [m],
    Tp [s], gamma; these three are not used by the other sea states), "spectrum" (needs
    ``measured_spectrum`` = (f [Hz], S [m^2/Hz]), checked by ``measured.check_spectrum``;
    synthesised like W1-W3) or "record" (needs ``record_components`` = (f [Hz], a [m],
    phase [rad]), the sea at
    the buoy zeta(buoy_x, t) = sum a cos(phase - 2 pi f t) of ``record.fit_record``: a
    deterministic first-order sea, so wave_seed, n_components, frequency_spacing and
    second_order do not apply to it, and scale_to_Hs must be off).
    wave_seed: seed of the random phases. water_depth [m] > 0. n_components: 0 = the
    measured bins as they are (JONSWAP: JONSWAP_N_DEFAULT frequencies), > 1 = resampled onto
    that many uniform frequencies. second_order: the second-order terms of eqs.
    `WaveEquation`, `ParticleVelocityX/Z`. n_strips: see ``loads``. munk, drag, wave_inertia,
    strip_velocity, fluid_acceleration, froude_krylov_moment: the physics options
    (``components.waves.physics``; relative_velocity=True is the older spelling of
    drag="relative").
    buoy_x [m]: where zeta_buoy is measured. params: the vehicle (Table II).
    frequency_spacing: "uniform" (default), "geometric" or "random" frequencies where they
    are generated (JONSWAP, or a measured spectrum resampled with n_components >= 2;
    ``spectrum.frequencies``): uniform ones make the sea repeat itself after 1 / df.
    scale_to_Hs: scale the realised sea's amplitudes so that 4 sqrt(m0) = sum a^2 / 2 gives
    exactly Table I's Hs (W1-W3; the measured bins give 2.854 / 3.256 / 3.315 m against
    Table I's 2.78 / 3.47 / 3.24 m) or the JONSWAP Hs (its truncated band holds 99.5 %).
    Off by default: the paper's simulations are driven by the buoy's spectra, and Table I
    reads as the buoy's statistics of the same records (how the buoy computed Hs is not
    stated), so the measured spectra are taken as they are.
    """

    def __init__(self, *, sea_state: str = "W1", wave_seed: int = 0,
                 water_depth: float = 54.0, n_components: int = 0,
                 second_order: bool = True, n_strips: int = loads.DEFAULT_N_STRIPS,
                 relative_velocity: bool | None = None, buoy_x: float = 0.0,
                 Hs: float | None = None, Tp: float | None = None, gamma: float = 3.3,
                 munk: str = "absolute", drag: str = "absolute", wave_inertia: str = "paper",
                 strip_velocity: str = "centre", fluid_acceleration: str = "earth",
                 froude_krylov_moment: str = "none",
                 frequency_spacing: str = "uniform", scale_to_Hs: bool = False,
                 measured_spectrum=None, record_components=None, params: BlueROV2 = TABLE_II):
        if sea_state not in SEA_STATES:
            raise ValueError(f"unknown sea_state {sea_state!r}; valid: {list(SEA_STATES)}")
        self.sea_state = sea_state
        self.wave_seed = checks.integer("wave_seed", wave_seed, minimum=0)
        self.water_depth = checks.positive("water_depth", water_depth)
        self.n_components = checks.integer("n_components", n_components, minimum=0, maximum=limits.WAVE_COMPONENTS)
        if self.n_components == 1:
            raise ValueError("n_components must be 0 (measured bins) or >= 2, got 1")
        if not isinstance(second_order, (bool, np.bool_)):
            raise ValueError(f"second_order must be True or False, got {second_order!r}")
        self.second_order = bool(second_order)
        self.physics = from_flags(Physics(munk=munk, drag=drag, wave_inertia=wave_inertia,
                                          strip_velocity=strip_velocity,
                                          fluid_acceleration=fluid_acceleration,
                                          froude_krylov_moment=froude_krylov_moment),
                                  relative_velocity)
        self.n_strips = checks.integer("n_strips", n_strips, minimum=1, maximum=limits.STRIPS)
        self.buoy_x = float(checks.finite("buoy_x", buoy_x, shape=()))
        if not isinstance(params, BlueROV2):
            raise ValueError(f"params must be a BlueROV2, got {type(params).__name__}")
        self.params = params

        if frequency_spacing not in spectrum.SPACINGS:
            raise ValueError(f"frequency_spacing must be one of {list(spectrum.SPACINGS)}, "
                             f"got {frequency_spacing!r}")
        if not isinstance(scale_to_Hs, (bool, np.bool_)):
            raise ValueError(f"scale_to_Hs must be True or False, got {scale_to_Hs!r}")
        self.frequency_spacing = frequency_spacing
        self.scale_to_Hs = bool(scale_to_Hs)
        n = self.n_components or None
        if sea_state == "record":
            self.Hs = self.Tp = self.gamma = None
            self.spectrum = None
            self.waves = self._record_sea(record_components)
            return
        if sea_state == "JONSWAP":
            if Hs is None or Tp is None:
                raise ValueError(f"sea_state 'JONSWAP' needs Hs and Tp, got Hs={Hs!r}, "
                                 f"Tp={Tp!r}")
            self.Hs = checks.positive("Hs", Hs)
            self.Tp = checks.positive("Tp", Tp)
            self.gamma = checks.positive("gamma", gamma)
            f = spectrum.frequencies(JONSWAP_F_RANGE[0] / self.Tp, JONSWAP_F_RANGE[1] / self.Tp,
                                     n or JONSWAP_N_DEFAULT, frequency_spacing, self.wave_seed)
            S = spectrum.jonswap(f, self.Hs, self.Tp, self.gamma)
            n = None  # already on its grid
        elif sea_state == "spectrum":
            self.Hs = self.Tp = self.gamma = None
            if self.scale_to_Hs:
                raise ValueError("scale_to_Hs applies to W1-W3 (Table I's Hs) and JONSWAP; a measured "
                                 "spectrum is taken as it is")
            if measured_spectrum is None:
                raise ValueError("sea_state 'spectrum' needs measured_spectrum = (f, S)")
            f, S = measured.check_spectrum(*measured_spectrum, depth=self.water_depth, where="spectrum",
                                           g=self.params.g)
        else:
            self.Hs = self.Tp = self.gamma = None
            f, S = spectrum.buoy_spectrum(sea_state)
        self.spectrum = (f, S)
        waves = WaveComponents.from_spectrum(
            f, S, self.water_depth, self.wave_seed, n_components=n,
            second_order=self.second_order, spacing=frequency_spacing)
        if self.scale_to_Hs:
            target = self.Hs if sea_state == "JONSWAP" else spectrum.TABLE_I[sea_state][1]
            ratio = target / (4.0 * np.sqrt(0.5 * np.sum(waves.amplitude ** 2)))
            waves = WaveComponents(amplitude=waves.amplitude * ratio, omega=waves.omega,
                                   k=waves.k, phase=waves.phase, depth=waves.depth,
                                   second_order=waves.second_order, g=waves.g)
        self.waves = waves

    def _record_sea(self, components) -> WaveComponents:
        if components is None:
            raise ValueError("sea_state 'record' needs record_components = (f, a, phase)")
        if self.scale_to_Hs:
            raise ValueError("scale_to_Hs applies to W1-W3 (Table I's Hs) and JONSWAP; a record's sea "
                             "is the record's")
        f, a, phase = (checks.finite(name, value) for name, value in
                       zip(("record frequency", "record amplitude", "record phase"), components))
        if not f.ndim == a.ndim == phase.ndim == 1 or not f.size == a.size == phase.size:
            raise ValueError(f"record_components must be three 1-D arrays of one length, got shapes "
                             f"{f.shape}, {a.shape}, {phase.shape}")
        if f.size == 0:
            raise ValueError("record_components hold no component")
        lo = dispersion.shallow_water_frequency(self.water_depth, self.params.g)
        if np.any(f < lo) or np.any(np.diff(f) <= 0.0):
            raise ValueError(f"record frequencies must be strictly increasing and >= {lo:.4g} Hz (the "
                             f"shallow-water limit on {self.water_depth:g} m of water), got {f!r}")
        return record.record_waves(f, a, phase, self.water_depth, self.buoy_x, self.params.g)

    # ------------------------------------------------------------------ Component
    def _pose(self, inputs: Mapping[str, np.ndarray], above_surface: bool = False):
        if "eta" not in inputs:
            raise ValueError(f"input port 'eta' = [x, depth, theta] is missing, got ports "
                             f"{sorted(inputs)}")
        eta = checks.finite("eta", inputs["eta"], shape=(3,))
        nu = inputs.get("nu")
        if nu is not None:
            nu = checks.finite("nu", nu, shape=(3,))
        elif self.physics.needs_velocity:
            raise ValueError(f"input port 'nu' = [u, w, q] is needed with {self.physics}")
        if above_surface and eta[1] < 0.0:
            return eta, nu
        if not 0.0 <= eta[1] <= self.water_depth:
            where = "above the still-water surface" if eta[1] < 0.0 else "below the seabed"
            raise ValueError(f"eta[1] (depth) = {float(eta[1])!r} m is {where} "
                             f"(water depth {self.water_depth!r} m)")
        return eta, nu

    def output(self, t: float, inputs: Mapping[str, np.ndarray]) -> Dict[str, np.ndarray]:
        t = checks.finite("t", t, shape=()).reshape(1)
        eta, nu = self._pose(inputs, above_surface=True)
        if eta[1] < 0.0:   # breached: no wave load on a hull out of the water (docstring)
            zeta = self.waves._elevation(np.array([self.buoy_x, eta[0]]), np.repeat(t, 2))
            return {"zeta_buoy": zeta[0:1], "tau_E": np.zeros(3), "zeta_vehicle": zeta[1:2],
                    "v_p": np.zeros(2)}
        tau, u_c, w_c = loads._evaluate(
            self.waves, eta[0:1], eta[1:2], eta[2:3], t, self.params, self.n_strips,
            self.physics, None if nu is None else nu[None, :])
        zeta = self.waves._elevation(np.array([self.buoy_x, eta[0]]), np.repeat(t, 2))
        return {
            "zeta_buoy": zeta[0:1],
            "tau_E": tau[0],
            "zeta_vehicle": zeta[1:2],
            "v_p": np.array([u_c[0], w_c[0]]),
        }

    def advance(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        checks.finite("t", t, shape=())
        checks.positive("h", h)
        self._pose(inputs)
