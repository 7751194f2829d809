"""A small pythonfmu FMU for testing ``python -m fmus check``, correct unless ``DEFECT`` says
otherwise. The tests write one copy of this script per variant (``DEFECT`` and the class name
replaced, so that every FMU has its own module name and model identifier) and build it.

Model: one state x with x' = 1 + u from x(0) = x0; outputs x (no direct feedthrough) and
y = gain * x + u (depends on the input u). x0 is a fixed parameter, gain a tunable one.

Correct behaviour, which the checker expects of any FMU:

* the outputs can be read in Initialization Mode and equal those right after it;
* a fixed parameter set after initialisation is ignored with an error-level log message (a
  pythonfmu setter cannot return a status: raising would make it fmi2Fatal);
* a non-finite input is refused with an error-level log message and the next step returns
  False (fmi2Discard), and the instance keeps answering;
* the FMU state is the instance's own, and get/set/serialise restores it exactly;
* the step is exact for any step size (so it may declare a variable step size); the
  ``minimal`` variant declares a fixed step size and refuses any other; the ``euler`` variant
  integrates x' = 1 + u - x with explicit Euler, so that its results depend on the step
  (legitimately: they converge as the step halves).

Defects (one per variant):

``casadi_exit``    keeps a CasADi Function in the instance (pythonfmu 0.7.0 then crashes at exit)
``step_lie``       declares a variable step size but always advances by 0.1 s
``late_param``     ignores a change of the tunable ``gain`` after initialisation
``shared_global``  keeps its state in a module global, shared by all instances
``nan_raise``      raises on a non-finite input (pythonfmu makes that fmi2Fatal)
``undeclared``     y reads u but ModelStructure declares no dependency
``fixed_accepted`` takes a fixed parameter set after initialisation, silently
``abort_late``     aborts the process in the step from t = 0.5 s (a crash the checker reports)
``reset_kept``     keeps the last ``gain`` set in a module global that a new instance starts from,
                   so it survives fmi2Reset (which makes a new instance of the class)
``start_rounded``  x0 = 0.1**2, which pythonfmu's 16 significant digits write as 0.01
"""
import math

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

DEFECT = "none"
FIXED_STEP = 0.1

_SHARED = {"x": 0.0}  # the state, for the "shared_global" defect only
_KEPT = {}            # the last gain set, for the "reset_kept" defect only
_RELEASE_REGISTERED = []


def _release_wrapper_at_exit(resources, model_identifier):
    """Work around pythonfmu 0.7.0's exit-time use-after-free (docs/known-issues.md): when
    the host's Python exits, release the wrapper's interpreter state while it is still valid,
    so that its library destructor later finds an empty pointer. Only in a host that runs
    Python itself (FMPy): when the wrapper started the interpreter (a C host), that release is
    what finalises Python, and it must not be re-entered from an exit handler."""
    import atexit
    import ctypes
    import os
    import sys
    if _RELEASE_REGISTERED or not resources or not getattr(sys, "orig_argv", None):
        return
    name = {"linux": "linux64", "darwin": "darwin64"}.get(sys.platform, "win64")
    ext = {"linux64": ".so", "darwin64": ".dylib"}.get(name, ".dll")
    lib = os.path.join(os.path.dirname(os.path.abspath(resources)), "binaries", name,
                       model_identifier + ext)
    if not os.path.isfile(lib):
        return

    def release():
        try:
            ctypes.CDLL(lib).finalizePythonInterpreter()
        except (OSError, AttributeError):
            pass
    atexit.register(release)
    _RELEASE_REGISTERED.append(lib)


class Checkee(Fmi2Slave):
    description = "checker test FMU: x' = 1 + u, y = gain x + u"
    default_experiment = (None if DEFECT == "minimal"
                          else DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=FIXED_STEP))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x0 = 0.1 ** 2 if DEFECT == "start_rounded" else 0.5
        self.gain = _KEPT.get("gain", 2.0) if DEFECT == "reset_kept" else 2.0
        self.u = 0.0
        self._gain_used = self.gain
        self._x = self.x0
        self._initialised = False
        self._bad_input = None
        _release_wrapper_at_exit(self.resources, type(self).__name__)
        if DEFECT == "casadi_exit":
            import casadi
            s = casadi.SX.sym("s")
            self._f = casadi.Function("f", [s], [2 * s])
        self.register_variable(Real(
            "x0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
            initial=Fmi2Initial.exact, description="initial state",
            getter=lambda: self.x0, setter=self._set_x0))
        self.register_variable(Real(
            "gain", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable,
            initial=Fmi2Initial.exact, description="output gain",
            getter=lambda: self.gain, setter=self._set_gain))
        self.register_variable(Real(
            "u", causality=Fmi2Causality.input, description="rate input",
            getter=lambda: self.u, setter=self._set_u))
        self.register_variable(Real(
            "x", causality=Fmi2Causality.output, initial=Fmi2Initial.exact, description="state",
            getter=lambda: self.state if self._initialised else self.x0))
        self.register_variable(Real(
            "y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
            description="gain x + u", getter=lambda: self._y()))

    # -- state: the instance's own, or the module's for the shared_global defect
    @property
    def state(self):
        return _SHARED["x"] if DEFECT == "shared_global" else self._x

    @state.setter
    def state(self, value):
        if DEFECT == "shared_global":
            _SHARED["x"] = value
        else:
            self._x = value

    def _y(self):
        gain = self._gain_used if DEFECT == "late_param" else self.gain
        return gain * (self.state if self._initialised else self.x0) + self.u

    # -- setters
    def _set_x0(self, value):
        if self._initialised and DEFECT == "fixed_accepted":
            self.x0 = self.state = float(value)
            return
        if self._initialised:
            self.log("x0 is a fixed parameter: not changed after initialisation", Fmi2Status.error)
            return
        self.x0 = float(value)

    def _set_gain(self, value):
        self.gain = float(value)
        if DEFECT == "reset_kept":
            _KEPT["gain"] = self.gain

    def _set_u(self, value):
        value = float(value)
        if not math.isfinite(value):
            if DEFECT == "nan_raise":
                raise ValueError(f"u = {value}")
            self.log(f"u: refused the non-finite value {value}", Fmi2Status.error)
            self._bad_input = value
            return
        self._bad_input = None
        self.u = value

    # -- FMI calls
    def exit_initialization_mode(self):
        self.state = self.x0
        self._gain_used = self.gain
        self._initialised = True

    def do_step(self, current_time, step_size):
        if self._bad_input is not None:
            self.log(f"step refused: the input u was {self._bad_input}", Fmi2Status.error)
            return False
        if DEFECT == "minimal" and abs(step_size - FIXED_STEP) > 1e-12:
            self.log(f"step size {step_size} refused: only {FIXED_STEP} s", Fmi2Status.error)
            return False
        if DEFECT == "abort_late" and current_time >= 0.5 - 1e-9:
            import os
            os.abort()
        h = FIXED_STEP if DEFECT == "step_lie" else step_size
        decay = self.state if DEFECT == "euler" else 0.0
        self.state = self.state + h * (1.0 + self.u - decay)
        return True

    def _get_fmu_state(self):
        return {"x": self.state, "x0": self.x0, "gain": self.gain, "gain_used": self._gain_used,
                "u": self.u, "initialised": self._initialised}

    def _set_fmu_state(self, s):
        self.state, self.x0, self.gain = s["x"], s["x0"], s["gain"]
        self._gain_used, self.u, self._initialised = s["gain_used"], s["u"], s["initialised"]

    # -- model description: the output dependencies
    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        index = {sv.get("name"): i + 1 for i, sv in enumerate(root.find("ModelVariables"))}
        deps = {"x": "", "y": "" if DEFECT == "undeclared" else str(index["u"])}
        by_index = {i: n for n, i in index.items()}
        for unknown in root.find("ModelStructure/Outputs"):
            d = deps[by_index[int(unknown.get("index"))]]
            unknown.set("dependencies", d)
            unknown.set("dependenciesKind", " ".join(["dependent"] * len(d.split())))
        return root
