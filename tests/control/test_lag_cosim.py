"""The lag compensation through the co-simulation master and the FMUs (``lag_steps``,
``components.control.lag``): the limit case of the module docstring, with the master's own
Jacobi stepping.

The loop has no EKF and no waves: the vehicle's noise-free measurement y (a state output)
feeds the NMPC directly, so under Jacobi the estimate reaches the controller on time and only
the command is one step late: ``lag_steps = 1``. The vehicle starts at rest at the mission's
start point (where the inputs' start values are too, so the first Jacobi read agrees with
Gauss-Seidel's however the master initialises), and the reference is a 1 m square in 20 s
whose ramp starts at 2 s. The compensated Jacobi run then
reproduces the Gauss-Seidel run of the uncompensated NMPC exactly; the uncompensated Jacobi
run does not.
"""
import numpy as np
import pytest

from orchestrator import scenario as sc
from orchestrator.run import run

pytestmark = pytest.mark.slow   # NMPC co-simulations: about 9 s of CPU

LOOP = """
name = "nmpc_lag_still"
[experiment]
start = 0.0
stop = 12.0
step = 0.1
warmup = 2.0
algorithm = "gauss-seidel"
[fmus.vehicle]
fmu = "Vehicle"
parameters = {{ "sigma.x" = 0.0, "sigma.depth" = 0.0, "sigma.theta" = 0.0, "sigma.u" = 0.0, "sigma.w" = 0.0, "sigma.q" = 0.0 }}
[fmus.reference]
fmu = "Reference"
parameters = {{ side = 1.0 }}
[fmus.controller]
fmu = "NMPC"
parameters = {{ timing = false, "Q.theta" = 5.0e4, "P.theta" = 5.0e4, lag_steps = {lag} }}
[[connections]]
from = "vehicle.y"
to = "controller.x_hat"
[[connections]]
from = "reference.x_ref_horizon"
to = "controller.x_ref_horizon"
[[connections]]
from = "controller.mu"
to = "vehicle.mu"
[output]
record = ["vehicle.eta", "vehicle.nu", "controller.mu", "reference.x_ref"]
[metrics]
solver = "controller.stats"
"""


@pytest.fixture(scope="module")
def fmu_dir(project_fmu_dir):
    return project_fmu_dir


def series(tmp_path, fmu_dir, lag, algorithm):
    scenario = sc.loads(LOOP.format(lag=lag), default_name=f"lag{lag}_{algorithm}", base_dir=tmp_path)
    out = run(scenario, out_dir=tmp_path / f"lag{lag}_{algorithm}", fmu_dir=fmu_dir, algorithm=algorithm,
              figures=False, log=None)
    assert out.ok, out.result.message
    path = out.out_dir / "timeseries.csv"
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    keep = [i for i, n in enumerate(header) if n.startswith(("vehicle.", "controller.mu"))]
    return data[:, keep]


def test_compensated_jacobi_run_is_the_gauss_seidel_run(tmp_path, fmu_dir):
    gauss_seidel = series(tmp_path, fmu_dir, 0, "gauss-seidel")
    compensated = series(tmp_path, fmu_dir, 1, "jacobi")
    np.testing.assert_array_equal(compensated, gauss_seidel)
    delayed = series(tmp_path, fmu_dir, 0, "jacobi")
    assert np.abs(delayed - gauss_seidel).max() > 1e-3
