"""Code isolation: an FMU runs its own build's code whatever else its host process has imported
(components/fmi/build.py, "Code isolation"). Each case runs in a fresh Python process, as a
foreign host would."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from components.fmi import build as fmi_build

from .harness import FmuCase, built

pytestmark = pytest.mark.slow   # FMUs built and run in subprocesses

REFERENCE = FmuCase("Reference", params={"mission_start": 1.0, "mission_duration": 4.0}, n_steps=30)

RUN = """
import json, sys
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave

def run(path, name):
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="Reference", instanceName=name)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr["mission_start"], vr["mission_duration"]], [1.0, 4.0])
    fmu.exitInitializationMode()
    return fmu, [vr["x_ref.x"], vr["x_ref.depth"]]

fmus = [run(p, f"i{i}") for i, p in enumerate(sys.argv[1:])]
rows = {i: [] for i in range(len(fmus))}
for k in range(30):
    for i, (fmu, out) in enumerate(fmus):
        rows[i].append(fmu.getReal(out))
        fmu.doStep(0.1 * k, 0.1)
for fmu, _ in fmus:
    fmu.terminate()
    fmu.freeInstance()
print(json.dumps(rows))
"""


def host(tmp: Path, prelude: str, *fmus: Path) -> dict:
    script = tmp / "host.py"
    script.write_text(textwrap.dedent(prelude) + RUN)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp), sysconfig.get_paths()["purelib"]])
    proc = subprocess.run([sys.executable, "-S", str(script), *map(str, fmus)], cwd=tmp, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"host failed (exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return {int(k): np.array(v) for k, v in json.loads(proc.stdout.strip().splitlines()[-1]).items()}


def expected_reference() -> np.ndarray:
    from components.reference.square import Reference
    model = Reference(start_x=50.0, start_depth=8.0, side=5.0, mission_start=1.0, mission_duration=4.0,
                      dt=0.1, horizon=50)
    return np.array([model.output(0.1 * k)["x_ref"][:2] for k in range(30)])


def test_a_host_module_called_components_does_not_shadow_the_fmus_code(tmp_path):
    fmu = built(REFERENCE, fmi_build.default_fmu_dir())
    pkg = tmp_path / "components"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("HOST = True\n")
    rows = host(tmp_path, "import components\nassert components.HOST\n", fmu)
    np.testing.assert_array_equal(rows[0], expected_reference())


def another_build(fmu: Path, dest: Path) -> Path:
    """The same FMU from other sources: its bundled package renamed as a build of other sources
    is, and the mission's side 1.5 times as long in that package's code."""
    with zipfile.ZipFile(fmu) as z:
        files = {n: z.read(n) for n in z.namelist()}
    old = next(re.match(r"resources/(wave_preview_[0-9a-f]+)/", n).group(1) for n in files
               if re.match(r"resources/wave_preview_[0-9a-f]+/", n))
    new = "wave_preview_" + "0" * 16
    out = {}
    for name, data in files.items():
        if name.startswith("resources/") and name.endswith((".py", ".txt")):
            data = data.replace(old.encode(), new.encode())
            if name.endswith("reference/square.py"):
                patched = data.replace(b'self.side = checks.positive("side", side)',
                                       b'self.side = 1.5 * checks.positive("side", side)')
                assert patched != data
                data = patched
        entry = files["resources/slavemodule.txt"].decode().strip()
        name = name.replace(old, new).replace(f"resources/{entry}.py", f"resources/{entry}_other.py")
        if name == "resources/slavemodule.txt":
            data = (entry + "_other").encode()
        out[name] = data
    path = dest / "ReferenceOther.fmu"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in out.items():
            z.writestr(name, data)
    return path


def test_two_builds_in_one_process_each_run_their_own_code(tmp_path):
    fmu = built(REFERENCE, fmi_build.default_fmu_dir())
    other = another_build(fmu, tmp_path)
    expected = expected_reference()
    longer = expected.copy()
    longer[:, 0] = 50.0 + 1.5 * (expected[:, 0] - 50.0)
    longer[:, 1] = 8.0 + 1.5 * (expected[:, 1] - 8.0)
    assert not np.array_equal(expected, longer)   # the mission leaves its start in 30 steps
    for order in ((fmu, other), (other, fmu)):       # whichever build is loaded first
        rows = host(tmp_path, "", *order)
        for i, path in enumerate(order):
            np.testing.assert_allclose(rows[i], longer if path == other else expected, rtol=0, atol=1e-12,
                                          err_msg=f"{path.name} loaded {'first' if i == 0 else 'second'}")
