"""A uni-directional sea as a sum of regular components, and its kinematics.

``WaveComponents`` is the one representation of a sea used everywhere: the true sea of the
``WaveField`` (from a spectrum, random phases) and the sea reconstructed by the DSWP
predictor (from an FFT of the buoy record) are both instances of it, so both use the same
elevation, particle-kinematics and load code.

Component i has amplitude a_i = H_i / 2 [m], angular frequency omega_i [rad/s], wavenumber
k_i [1/m] and phase eps_i [rad]; its phase at (x, t) is

    theta_i = k_i x - omega_i t + eps_i            (x along the direction of travel)

In the wave frame (z up, z = 0 still water, seabed z = -d; see ``components.frames``):

* surface elevation, eq. `WaveEquation` (second-order term as printed in the paper,
  i.e. the deep-water Stokes correction):

      zeta = sum a_i cos theta_i + [ sum (1/2) k_i a_i^2 cos 2 theta_i ]

* particle velocity, eqs. `ParticleVelocityX` / `ParticleVelocityZ`, c_i = omega_i / k_i:

      u_p = sum g H_i/(2 c_i) cosh k_i(z+d)/cosh k_i d cos theta_i
            + [ (3/16) c_i k_i^2 H_i^2 cosh 2k_i(z+d) / sinh^4 k_i d cos 2 theta_i ]
      w_p = sum g H_i/(2 c_i) sinh k_i(z+d)/cosh k_i d sin theta_i
            + [ (3/16) c_i k_i^2 H_i^2 sinh 2k_i(z+d) / sinh^4 k_i d sin 2 theta_i ]

  (w_p positive up); bracketed terms only when ``second_order`` is set. With k_i from the
  finite-depth dispersion relation g H/(2c) / cosh kd = a omega / sinh kd, the textbook
  form; the printed form g a k / omega is kept so that a predictor using another k (e.g.
  the deep-water k = omega^2 / g of the paper's DSWP) gets the paper's velocity.
* particle acceleration: the analytic local time derivatives (du_p/dt, dw_p/dt) at fixed
  points (d/dt cos theta = omega sin theta, d/dt cos 2theta = 2 omega sin 2theta).

``depth = math.inf`` is deep water: the depth profiles become e^{kz} and the second-order
velocity terms vanish. The hyperbolic ratios are evaluated as exponentials
(cosh k(z+d)/cosh kd = (e^{kz} + e^{-k(z+2d)}) / (1 + e^{-2kd}), ...), which cannot
overflow for any kd at or below the still-water level.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import checks, limits
from ..parameters import GRAVITY
from . import dispersion, spectrum

# Above this many (point x component) elements the evaluation is done in chunks, so that a
# long record never builds huge temporaries.
_CHUNK_ELEMENTS = 1 << 20


def _readonly(name: str, value, n: int | None = None) -> np.ndarray:
    arr = np.array(checks.finite(name, value), dtype=float)  # a private copy
    if arr.ndim != 1 or (n is not None and arr.size != n):
        want = "a 1-D array" if n is None else f"a 1-D array of {n} values"
        raise ValueError(f"{name} must be {want}, got shape {arr.shape}: {value!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class WaveComponents:
    """Regular components of a uni-directional sea (see the module docstring).

    amplitude [m] (a_i = H_i/2, >= 0), omega [rad/s] (> 0), k [1/m] (> 0), phase [rad]:
    1-D arrays of equal length. depth [m] > 0 (math.inf: deep water). second_order: add
    the second-order terms of eqs. `WaveEquation`, `ParticleVelocityX/Z`.
    """

    amplitude: np.ndarray
    omega: np.ndarray
    k: np.ndarray
    phase: np.ndarray
    depth: float
    second_order: bool = True
    g: float = GRAVITY
    # Per-component constants, computed once (evaluation is then products and sums).
    _c: dict = field(init=False, repr=False)

    def __post_init__(self):
        a = _readonly("amplitude", self.amplitude)
        n = a.size
        if n == 0:
            raise ValueError("amplitude must hold at least one component, got an empty array")
        omega = _readonly("omega", self.omega, n)
        k = _readonly("k", self.k, n)
        eps = _readonly("phase", self.phase, n)
        if np.any(a < 0.0):
            raise ValueError(f"amplitude must be >= 0 m, got {a!r}")
        if not np.all(omega > 0.0):
            raise ValueError(f"omega must be > 0 rad/s, got {omega!r}")
        if not np.all(k > 0.0):
            raise ValueError(f"k must be > 0 1/m, got {k!r}")
        d = dispersion._depth(self.depth)
        g = checks.positive("g", self.g)
        if not isinstance(self.second_order, (bool, np.bool_)):
            raise ValueError(f"second_order must be True or False, got {self.second_order!r}")
        for name, value in (("amplitude", a), ("omega", omega), ("k", k), ("phase", eps),
                            ("depth", d), ("g", g), ("second_order", bool(self.second_order))):
            object.__setattr__(self, name, value)
        self._set_constants()

    @classmethod
    def _prevalidated(cls, amplitude, omega, k, phase, depth, second_order, g):
        """Components from arrays a caller has already validated (the DSWP predictor's per-step
        estimate on its fixed grid: amplitudes >= 0 and finite, omega and k > 0, phases
        finite, depth and g from its own checked parameters). No copies, no checks; the
        arrays are made read-only. The same constants as the checked constructor."""
        self = object.__new__(cls)
        for name, value in (("amplitude", amplitude), ("omega", omega), ("k", k), ("phase", phase)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        for name, value in (("depth", float(depth)), ("g", float(g)), ("second_order", bool(second_order))):
            object.__setattr__(self, name, value)
        self._set_constants()
        return self

    def _set_constants(self):
        a, omega, k, d, g, n = self.amplitude, self.omega, self.k, self.depth, self.g, self.amplitude.size
        deep = math.isinf(d)
        q = np.zeros(n) if deep else np.exp(-2.0 * k * d)  # e^{-2kd}
        # g H / (2c), times the 1 / (1 + e^{-2kd}) of the depth profiles
        # cosh k(z+d) / cosh kd = (e^{kz} + e^{-k(z+2d)}) / (1 + e^{-2kd}) (see _kinematics).
        a1 = g * a * k / omega / (1.0 + q)
        c = {
            "deep": deep,
            "a_cos": a,                                     # elevation, 1st order
            "a1": a1,
            "a1_omega": a1 * omega,
            "second": bool(self.second_order),
            "m2kd": -2.0 * k * d if not deep else None,
        }
        if self.second_order:
            c["a_cos2"] = 0.5 * k * a * a                   # elevation, 2nd order
            if not deep:
                # (3/16) c k^2 H^2 = (3/4) omega k a^2, times the depth-independent
                # factor 8 q / (1 - q)^4 of cosh 2k(z+d) / sinh^4 kd (see _kinematics).
                a2 = 0.75 * omega * k * a * a * 8.0 * q / (-np.expm1(-2.0 * k * d)) ** 4
                c["a2"] = a2
                c["a2_2omega"] = 2.0 * omega * a2
        object.__setattr__(self, "_c", c)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_omega(cls, amplitude, omega, phase, depth, second_order: bool = True,
                   dispersion_relation: str = "finite", g: float = GRAVITY):
        """Components with k from the dispersion relation: "finite" (omega^2 = g k tanh kd,
        exact) or "deep" (k = omega^2 / g, as in the paper's DSWP predictor)."""
        if dispersion_relation == "finite":
            k = dispersion.wavenumber(omega, depth, g)
        elif dispersion_relation == "deep":
            k = dispersion.deep_water_wavenumber(omega, g)
        else:
            raise ValueError(f"dispersion_relation must be 'finite' or 'deep', "
                             f"got {dispersion_relation!r}")
        return cls(amplitude=amplitude, omega=omega, k=k, phase=phase, depth=depth,
                   second_order=second_order, g=g)

    @classmethod
    def from_spectrum(cls, f, S, depth, seed, n_components=None, f_range=None,
                      second_order: bool = True, dispersion_relation: str = "finite",
                      g: float = GRAVITY, spacing: str = "uniform"):
        """A random-phase realisation of the spectrum S(f) [m^2/Hz] at frequencies f [Hz].

        a_i = sqrt(2 S_i df_i) with each bin's own width df_i (``spectrum.bin_widths``);
        phases uniform on [0, 2 pi) from ``np.random.default_rng(seed)``. With
        ``n_components`` (>= 2) the spectrum is linearly interpolated (zero outside the
        given frequencies) onto that many frequencies of ``spacing``
        (``spectrum.frequencies``: uniform, geometric or random, the last drawn from
        ``seed``) over ``f_range``
        (default: [f[0], f[-1]]); otherwise the given bins are used as they are
        (those inside ``f_range`` if it is given).
        """
        f = spectrum._frequencies(f)
        S = checks.finite("S", S, shape=f.shape)
        if np.any(S < 0.0):
            raise ValueError(f"S must be >= 0 m^2/Hz, got {S!r}")
        seed = checks.integer("seed", seed, minimum=0)
        if f_range is None:
            lo, hi = float(f[0]), float(f[-1])
        else:
            fr = checks.finite("f_range", f_range, shape=(2,))
            lo, hi = float(fr[0]), float(fr[1])
            if not 0.0 < lo < hi:
                raise ValueError(f"f_range must be (f_lo, f_hi) with 0 < f_lo < f_hi Hz, "
                                 f"got {f_range!r}")
        if n_components is None:
            keep = (f >= lo) & (f <= hi)
            if keep.sum() < 2:
                raise ValueError(f"f_range {f_range!r} keeps fewer than 2 of the frequencies "
                                 f"{f!r}")
            f_c, S_c = f[keep], S[keep]
        else:
            n = checks.integer("n_components", n_components, minimum=2, maximum=limits.WAVE_COMPONENTS)
            f_c = spectrum.frequencies(lo, hi, n, spacing, seed)
            S_c = np.interp(f_c, f, S, left=0.0, right=0.0)
        amplitude = np.sqrt(2.0 * S_c * spectrum.bin_widths(f_c))
        phase = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, f_c.size)
        return cls.from_omega(amplitude, 2.0 * np.pi * f_c, phase, depth,
                              second_order=second_order,
                              dispersion_relation=dispersion_relation, g=g)

    # ------------------------------------------------------------------ properties
    @property
    def n_components(self) -> int:
        return self.amplitude.size

    @property
    def frequency(self) -> np.ndarray:
        """f_i = omega_i / (2 pi) [Hz]."""
        return self.omega / (2.0 * np.pi)

    @property
    def celerity(self) -> np.ndarray:
        """c_i = omega_i / k_i [m/s]."""
        return self.omega / self.k

    # ------------------------------------------------------------------ evaluation
    def elevation(self, x, t) -> np.ndarray:
        """Surface elevation zeta(x, t) [m], eq. `WaveEquation`; x [m], t [s] broadcast."""
        x = checks.finite("x", x)
        t = checks.finite("t", t)
        xb, tb = np.broadcast_arrays(x, t)
        out = np.empty(xb.size)
        for sl in self._chunks(xb.size):
            out[sl] = self._elevation(xb.ravel()[sl], tb.ravel()[sl])
        return out.reshape(xb.shape)

    def velocity(self, x, z, t) -> tuple[np.ndarray, np.ndarray]:
        """(u_p, w_p) [m/s] in the wave frame (w_p positive up), eqs.
        `ParticleVelocityX/Z`; x, z (up, 0 at still water) [m] and t [s] broadcast."""
        u, w, _, _ = self.kinematics(x, z, t)
        return u, w

    def acceleration(self, x, z, t) -> tuple[np.ndarray, np.ndarray]:
        """(du_p/dt, dw_p/dt) [m/s^2]: local time derivatives at fixed points, wave frame."""
        _, _, du, dw = self.kinematics(x, z, t)
        return du, dw

    def kinematics(self, x, z, t):
        """(u_p, w_p, du_p/dt, dw_p/dt) at once (shares the trigonometry)."""
        x = checks.finite("x", x)
        z = checks.finite("z", z)
        t = checks.finite("t", t)
        if np.any(z < -self.depth):
            raise ValueError(f"z must be >= -depth = {-self.depth!r} m (above the seabed), "
                             f"got {z!r}")
        xb, zb, tb = np.broadcast_arrays(x, z, t)
        shape = xb.shape
        xf, zf, tf = xb.ravel(), zb.ravel(), tb.ravel()
        outs = [np.empty(xf.size) for _ in range(4)]
        for sl in self._chunks(xf.size):
            for o, r in zip(outs, self._kinematics(xf[sl], zf[sl], tf[sl])):
                o[sl] = r
        return tuple(o.reshape(shape) for o in outs)

    # ------------------------------------------------------------------ internals
    def _chunks(self, n_points: int):
        step = max(1, _CHUNK_ELEMENTS // self.n_components)
        if n_points == 0:
            return [slice(0, 0)]
        return [slice(i, min(i + step, n_points)) for i in range(0, n_points, step)]

    def _theta(self, x, t):
        """Phase theta_i = k_i x - omega_i t + eps_i, shape (points, components)."""
        return x[:, None] * self.k - (t[:, None] * self.omega - self.phase)

    def _elevation(self, x, t):
        c = self._c
        cos = np.cos(self._theta(x, t))
        zeta = cos @ c["a_cos"]
        if c["second"]:
            zeta += (2.0 * cos * cos - 1.0) @ c["a_cos2"]  # cos 2 theta
        return zeta

    def _kinematics(self, x, z, t):
        """Unvalidated kernel on 1-D point arrays (the load code calls it directly)."""
        c = self._c
        th = self._theta(x, t)
        cos, sin = np.cos(th), np.sin(th)
        kz = z[:, None] * self.k
        e = np.exp(kz)                                           # e^{kz}
        if c["deep"]:
            ch = sh = e
        else:
            f = np.exp(c["m2kd"] - kz)                           # e^{-k(z+2d)}
            ch = e + f                      # (1 + e^{-2kd}) cosh k(z+d) / cosh kd
            sh = e - f                      # (1 + e^{-2kd}) sinh k(z+d) / cosh kd
        ch_cos, sh_sin = ch * cos, sh * sin
        u = ch_cos @ c["a1"]
        w = sh_sin @ c["a1"]
        du = (ch * sin) @ c["a1_omega"]
        dw = -((sh * cos) @ c["a1_omega"])
        if c["second"] and not c["deep"]:
            # cosh 2k(z+d) / sinh^4 kd = 8 q (e^{2kz} + e^{-2k(z+2d)}) / (1 - q)^4 with
            # q = e^{-2kd}; the factor 8 q / (1 - q)^4 sits in a2.
            e2, f2 = e * e, f * f
            ch2, sh2 = e2 + f2, e2 - f2
            cos2 = 2.0 * cos * cos - 1.0
            sin2 = 2.0 * sin * cos
            u += (ch2 * cos2) @ c["a2"]
            w += (sh2 * sin2) @ c["a2"]
            du += (ch2 * sin2) @ c["a2_2omega"]
            dw -= (sh2 * cos2) @ c["a2_2omega"]
        return u, w, du, dw

    def _kinematics_held(self, x, z, t):
        """The kernel at m fixed points (x, z) and n times t (1-D arrays), each result
        (n, m): the same sums as :meth:`_kinematics` over every (time, point) pair.

        The phase splits as theta = a - b with a = k x + eps (per point) and b = omega t
        (per time), so by angle addition cos theta = cos a cos b + sin a sin b and
        sin theta = sin a cos b - cos a sin b (and the same for 2 theta): the
        trigonometry and the depth profiles are evaluated (m + n) times per component
        instead of m n, and each sum over components becomes a small matrix product
        (the predictor's horizon: 9 hull points, 51 times).
        """
        c = self._c
        a = x[:, None] * self.k + self.phase                     # (m, K)
        b = t[:, None] * self.omega                              # (n, K)
        ca, sa = np.cos(a), np.sin(a)
        cb, sb = np.cos(b), np.sin(b)
        kz = z[:, None] * self.k
        e = np.exp(kz)
        if c["deep"]:
            ch = sh = e
        else:
            f = np.exp(c["m2kd"] - kz)
            ch, sh = e + f, e - f

        def cos_sum(wt, cos_a, sin_a, cos_b, sin_b):   # sum_K wt cos(a - b), (n, m)
            return cos_b @ (wt * cos_a).T + sin_b @ (wt * sin_a).T

        def sin_sum(wt, cos_a, sin_a, cos_b, sin_b):   # sum_K wt sin(a - b), (n, m)
            return cos_b @ (wt * sin_a).T - sin_b @ (wt * cos_a).T

        first = (ca, sa, cb, sb)
        u = cos_sum(ch * c["a1"], *first)
        w = sin_sum(sh * c["a1"], *first)
        du = sin_sum(ch * c["a1_omega"], *first)
        dw = -cos_sum(sh * c["a1_omega"], *first)
        if c["second"] and not c["deep"]:
            e2, f2 = e * e, f * f
            ch2, sh2 = e2 + f2, e2 - f2
            second = (2.0 * ca * ca - 1.0, 2.0 * sa * ca, 2.0 * cb * cb - 1.0, 2.0 * sb * cb)
            u += cos_sum(ch2 * c["a2"], *second)
            w += sin_sum(sh2 * c["a2"], *second)
            du += sin_sum(ch2 * c["a2_2omega"], *second)
            dw -= cos_sum(sh2 * c["a2_2omega"], *second)
        return u, w, du, dw
