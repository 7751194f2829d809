"""A minimal surge-heave-pitch controller FMU written with plain pythonfmu 0.7.0 (no import of
wave-preview-nmpc), to replace the C-PD in the co-simulation. Guide:
docs/guide/own-controller.md.

Law: a cascaded proportional controller in the body frame, per DoF

    e     = R(theta)^T [x_ref - x, depth_ref - depth],  theta_ref - theta   (body-frame error)
    nu_d  = Kp e                                                          (velocity demand)
    mu    = clip(Kv (nu_d - [u, w, q]), -1, 1)                            (generalised control)

with R(theta) the rotation of eq. 1 of the paper (x_dot = cos(theta) u + sin(theta) w,
depth_dot = -sin(theta) u + cos(theta) w).

Direct feedthrough, the FMI 2.0 way: ``mu`` at t_k is computed from the inputs set at t_k,
when the master reads it (in the output's getter), not in ``do_step``; and the model
description says so (``ModelStructure/Outputs``: each ``mu`` depends on the nine inputs;
``InitialUnknowns``: it can be read in Initialization Mode). A master that orders the FMUs by
those dependencies (Gauss-Seidel) then sets the estimate and the reference of t_k before it
reads mu_k, so the loop has no delay. Computing ``mu`` in ``do_step`` instead would give the
master the command computed from the inputs of t_{k-1}: a one-step delay.

Build, check and run (from the repository root)::

    pythonfmu build -f examples/custom_controller/pd_controller.py -d examples/custom_controller
    python -m fmus check examples/custom_controller/PDController.fmu
    python -m orchestrator run examples/custom_controller/pd_W1.toml
"""
import math

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

STATE = ("x", "depth", "theta", "u", "w", "q")       # x_hat: m, m, rad, m/s, m/s, rad/s
POSE = ("x", "depth", "theta")                      # x_ref: m, m, rad
DOF = ("surge", "heave", "pitch")                   # mu: 1
KP = (4.0, 4.5, 6.0)      # 1/s: velocity demand per unit error (surge, heave, pitch)
KV = (1.25, 1.5, 0.16)    # mu per m/s, m/s, rad/s of velocity error
START = {"x": 50.0, "depth": 8.0}                   # the paper's mission start


class PDController(Fmi2Slave):
    description = "Cascaded P controller: mu from the state estimate x_hat and the reference x_ref"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.1)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x_hat = [START.get(n, 0.0) for n in STATE]
        self.x_ref = [START.get(n, 0.0) for n in POSE]
        self.Kp, self.Kv = list(KP), list(KV)
        self._refused = None          # the last non-finite input, refused at the next step
        _release_wrapper_at_exit(self.resources, type(self).__name__)
        for block, names, what in (("Kp", DOF, "velocity demand per unit error"),
                                   ("Kv", DOF, "mu per unit velocity error")):
            for i, n in enumerate(names):
                self.register_variable(Real(
                    f"{block}.{n}", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable,
                    initial=Fmi2Initial.exact, description=f"{what} ({n})",
                    getter=lambda b=block, i=i: getattr(self, b)[i],
                    setter=lambda v, b=block, i=i: getattr(self, b).__setitem__(i, float(v))))
        for block, names, what in (("x_hat", STATE, "state estimate"), ("x_ref", POSE, "reference pose at t_k")):
            for i, n in enumerate(names):
                self.register_variable(Real(
                    f"{block}.{n}", causality=Fmi2Causality.input, description=f"{what} ({n})",
                    getter=lambda b=block, i=i: getattr(self, b)[i],
                    setter=lambda v, b=block, i=i, name=f"{block}.{n}": self._set_input(b, i, name, v)))
        for i, n in enumerate(DOF):
            # initial="calculated": no start value, the master reads it (also in Initialization Mode)
            self.register_variable(Real(
                f"mu.{n}", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                description=f"generalised control in [-1, 1] ({n})", getter=lambda i=i: self.mu()[i]))

    def _set_input(self, block, i, name, value):
        value = float(value)
        if not math.isfinite(value):
            # pythonfmu makes an exception fmi2Fatal: log, keep the last value, refuse the next step
            self.log(f"{name}: refused the non-finite value {value}", Fmi2Status.error)
            self._refused = name
            return
        getattr(self, block)[i] = value

    def mu(self):
        """The command from the inputs as they are now (the output's getter: direct feedthrough)."""
        x, depth, theta, u, w, q = self.x_hat
        ex, ez = self.x_ref[0] - x, self.x_ref[1] - depth
        c, s = math.cos(theta), math.sin(theta)
        e = (c * ex - s * ez, s * ex + c * ez, self.x_ref[2] - theta)
        nu = (u, w, q)
        return [max(-1.0, min(1.0, self.Kv[j] * (self.Kp[j] * e[j] - nu[j]))) for j in range(3)]

    def do_step(self, current_time, step_size):
        if self._refused is not None:
            self.log(f"step refused: the input {self._refused} was not finite", Fmi2Status.error)
            self._refused = None
            return False
        return True           # no state: the law is static

    def to_xml(self, model_options=dict()):
        """pythonfmu's model description plus what it leaves out: each output's dependencies
        (the inputs it is computed from) and the InitialUnknowns."""
        root = super().to_xml(model_options)
        variables = list(root.find("ModelVariables"))
        inputs = [str(i + 1) for i, sv in enumerate(variables) if sv.get("causality") == "input"]
        structure = root.find("ModelStructure")
        for unknown in structure.find("Outputs"):
            unknown.set("dependencies", " ".join(inputs))
            unknown.set("dependenciesKind", " ".join(["dependent"] * len(inputs)))
        initial = structure.makeelement("InitialUnknowns", {})
        for unknown in structure.find("Outputs"):
            initial.append(initial.makeelement("Unknown", {"index": unknown.get("index")}))
        structure.append(initial)
        return root


_RELEASE_REGISTERED = []


def _release_wrapper_at_exit(resources, model_identifier):
    """pythonfmu 0.7.0 corrupts the heap when its library is unloaded after the host's Python
    exited (docs/known-issues.md of wave-preview-nmpc): in a Python host (FMPy), release the
    wrapper's interpreter state at exit while it is still valid. Not in a C host, where that
    release is what finalises Python."""
    import atexit
    import ctypes
    import os
    import sys
    if _RELEASE_REGISTERED or not resources or not getattr(sys, "orig_argv", None):
        return
    platform = {"linux": "linux64", "darwin": "darwin64"}.get(sys.platform, "win64")
    ext = {"linux64": ".so", "darwin64": ".dylib"}.get(platform, ".dll")
    lib = os.path.join(os.path.dirname(os.path.abspath(resources)), "binaries", platform, model_identifier + ext)
    if not os.path.isfile(lib):
        return

    def release():
        try:
            ctypes.CDLL(lib).finalizePythonInterpreter()
        except (OSError, AttributeError):
            pass
    atexit.register(release)
    _RELEASE_REGISTERED.append(lib)
