"""Build the checker's test FMUs: one pythonfmu FMU per variant of ``fmus/checkee.py``."""
from __future__ import annotations

from pathlib import Path
from typing import Dict

from pythonfmu.builder import FmuBuilder

TEMPLATE = Path(__file__).resolve().parent / "fmus" / "checkee.py"

# Variant -> the one check it must fail ("" for none); the order is the build order.
VARIANTS: Dict[str, str] = {
    "none": "",
    "minimal": "",
    "euler": "",
    "casadi_exit": "exit-c",
    "step_lie": "variable-step",
    "late_param": "tunable-parameter",
    "shared_global": "instances",
    "nan_raise": "nan-input",
    "undeclared": "dependencies",
    "fixed_accepted": "fixed-parameter",
    "reset_kept": "reset",
    "start_rounded": "start-values",
}


def model_identifier(defect: str) -> str:
    return "Chk" + ("Good" if defect == "none" else "".join(w.title() for w in defect.split("_")))


def build_variant(defect: str, dest: Path) -> Path:
    """Write the script of one variant (its own module name and class) and build its FMU."""
    name = model_identifier(defect)
    src = TEMPLATE.read_text()
    assert 'DEFECT = "none"' in src and "class Checkee(" in src
    src = src.replace('DEFECT = "none"', f'DEFECT = "{defect}"').replace("class Checkee(", f"class {name}(")
    script = Path(dest) / f"chk_{defect}.py"
    script.write_text(src)
    fixed_step = defect == "minimal"
    out = FmuBuilder.build_FMU(
        script, dest=Path(dest) / f"{name}.fmu",
        canGetAndSetFMUstate=not fixed_step, canSerializeFMUstate=not fixed_step,
        canHandleVariableCommunicationStepSize=not fixed_step)
    return Path(out)


def build_c_fmu(dest: Path) -> Path:
    """``fmus/cfmu.c`` compiled with the C compiler into an FMU (Linux only): an FMU without
    Python for the checker."""
    import subprocess
    import zipfile

    from fmucheck.children import c_compiler, fmi_headers
    here = TEMPLATE.parent
    so = Path(dest) / "CFmu.so"
    subprocess.run([c_compiler(), "-shared", "-fPIC", "-O1", "-o", str(so), str(here / "cfmu.c"),
                    f"-I{fmi_headers()}", "-lm"], check=True, capture_output=True)
    out = Path(dest) / "CFmu.fmu"
    with zipfile.ZipFile(out, "w") as z:
        z.write(here / "cfmu.xml", "modelDescription.xml")
        z.write(so, "binaries/linux64/CFmu.so")
    return out
