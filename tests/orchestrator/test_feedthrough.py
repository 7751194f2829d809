"""Which outputs the Gauss-Seidel schedule reads after setting inputs they depend on
(orchestrator.feedthrough.expected), on the paper's loops; the probe itself is tested on a
plain pythonfmu controller in tests/examples/test_custom_controller.py."""
import re
from pathlib import Path

from orchestrator import feedthrough
from orchestrator import scenario as sc
from orchestrator.system import build_system

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def ports(found):
    port = lambda name: re.split(r"[.\[]", name)[0]  # noqa: E731
    return {(inst, port(o.name), tuple(sorted({port(v.name) for v in deps})))
            for inst, outs in found.items() for o, deps in outs}


def test_the_cpd_loop_expects_feedthrough_where_its_fmus_declare_it():
    system = build_system(sc.load(SCENARIOS / "cpd_W1.toml"), log=None)
    assert ports(feedthrough.expected(system, "gauss-seidel")) == {
        ("waves", "tau_E", ("eta", "nu")),            # the load at the pose of t_k
        ("ekf", "x_hat", ("y",)),                     # the estimate from the measurement of t_k
        ("controller", "mu", ("x_hat", "x_ref")),     # the command from both of t_k
    }
    assert feedthrough.expected(system, "jacobi") == {}   # every output is read before any input is set
    assert feedthrough.check(system) == []            # our FMUs are not probed: none is loaded


def test_the_nmpc_loop_expects_its_command_to_follow_the_preview():
    system = build_system(sc.load(SCENARIOS / "nmpc_W1.toml"), log=None)
    found = ports(feedthrough.expected(system, "gauss-seidel"))
    # the Real inputs: the Boolean preview_valid cannot be moved by a small amount
    assert ("controller", "mu", ("dtau_dnu", "tau_pred", "x_hat", "x_ref_horizon")) in found
    assert ("dswp", "tau_pred", ("x_hat", "zeta_buoy")) in found
