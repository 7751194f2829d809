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
    "casadi_exit": "exit-c",
    "step_lie": "variable-step",
    "late_param": "tunable-parameter",
    "shared_global": "instances",
    "nan_raise": "nan-input",
    "undeclared": "dependencies",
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
