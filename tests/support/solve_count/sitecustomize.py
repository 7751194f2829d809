"""Counts the NMPC's OCP solves and the DSWP's predictions in whatever process loads the FMUs
(a master, the C host, another tool): put this folder first on the process's PYTHONPATH and
name the result file in SOLVE_COUNT_OUT.

Each FMU imports its own copy of the models' package (``wave_preview_<hash>``), so the hook
patches the modules of every copy as they are imported: ``TrackingOcp.solve`` and
``RtiSolver.solve`` (one solve each), the DSWP model's ``output`` (one prediction) and the
adapter's ``do_step`` of the NMPC (the step boundaries). At exit the file gets JSON: the solves
and the predictions between consecutive steps of the NMPC (segment k ends with its step from
t_k; segment 0 holds the initialisation too), and how many solves repeated a problem already
solved (the same estimate, reference, load, previous command and initial guess)."""
import atexit
import hashlib
import importlib.abc
import json
import os
import sys

_EVENTS = {"solve": 0, "predict": 0, "repeated": 0}
_SEEN = set()
_SEGMENTS = []      # (solves, predictions) at each NMPC step
_SUFFIXES = (".control.nmpc_ocp", ".control.nmpc_rti", ".dswp.predictor", ".fmi.adapter")


def _counting_solve(orig):
    def solve(self, *args, **kwargs):
        import numpy as np
        digest = hashlib.sha1()
        for x in args[:5]:        # x_hat, ref, tau_E, mu_prev, the initial guess
            if x is not None:
                digest.update(np.ascontiguousarray(x, dtype=float).tobytes())
        key = (id(self), digest.digest())
        _EVENTS["solve"] += 1
        _EVENTS["repeated"] += key in _SEEN
        _SEEN.add(key)
        return orig(self, *args, **kwargs)
    return solve


def _patch(module):
    name = module.__name__
    if name.endswith(".control.nmpc_ocp"):
        module.TrackingOcp.solve = _counting_solve(module.TrackingOcp.solve)
    elif name.endswith(".control.nmpc_rti"):
        module.RtiSolver.solve = _counting_solve(module.RtiSolver.solve)
    elif name.endswith(".dswp.predictor"):
        cls = module.DSWP
        orig = cls.output

        def output(self, *args, **kwargs):
            _EVENTS["predict"] += 1
            return orig(self, *args, **kwargs)
        cls.output = output
    elif name.endswith(".fmi.adapter"):
        cls = module.ComponentSlave
        orig_step = cls.do_step

        def do_step(self, *args, **kwargs):
            ok = orig_step(self, *args, **kwargs)
            if type(self).__name__ == "NMPC":
                _SEGMENTS.append((_EVENTS["solve"], _EVENTS["predict"]))
            return ok
        cls.do_step = do_step


class _Loader(importlib.abc.Loader):
    def __init__(self, inner):
        self.inner = inner

    def create_module(self, spec):
        return self.inner.create_module(spec)

    def exec_module(self, module):
        self.inner.exec_module(module)
        _patch(module)


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path, target=None):
        if not fullname.endswith(_SUFFIXES):
            return None
        for finder in sys.meta_path:
            if finder is not self and hasattr(finder, "find_spec"):
                spec = finder.find_spec(fullname, path, target)
                if spec is not None:
                    spec.loader = _Loader(spec.loader)
                    return spec
        return None


def _write():
    out = os.environ.get("SOLVE_COUNT_OUT")
    if not out:
        return
    solves, predictions, last = [], [], (0, 0)
    for s, p in _SEGMENTS:
        solves.append(s - last[0])
        predictions.append(p - last[1])
        last = (s, p)
    with open(out, "w") as f:
        json.dump({"solves": solves, "predictions": predictions, "repeated": _EVENTS["repeated"],
                   "total_solves": _EVENTS["solve"], "total_predictions": _EVENTS["predict"]}, f)


sys.meta_path.insert(0, _Finder())
atexit.register(_write)
