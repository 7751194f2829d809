"""Upper bounds of the integer and size parameters (components/limits.py, docs/reliability.md
"Parameter bounds"): refused before any FMU is loaded (exit 2), by each model before it
allocates, and declared in every FMU's model description."""
import numpy as np
import pytest
from fmpy import read_model_description

from components import limits
from components.dswp.estimators import LeastSquares
from components.dswp.predictor import DSWP
from components.vehicle.model import Vehicle
from components.waves.field import WaveField
from orchestrator import cli
from orchestrator.system import choice_items

from .conftest import ROOT


def scenario_with(tmp_path, base: str, instance: str, parameters: str):
    """scenarios/<base>.toml with ``parameters`` given to ``instance`` (a short run)."""
    text = (ROOT / "scenarios" / f"{base}.toml").read_text()
    head = f'[fmus.{instance}]\nfmu = "'
    assert head in text
    at = text.index("\n", text.index(head)) + 1
    text = text[:at] + f"parameters = {{ {parameters} }}\n" + text[at:]
    path = tmp_path / f"{base}.toml"
    path.write_text(text.replace('"scenarios/', f'"{ROOT}/scenarios/'))
    return path


@pytest.mark.parametrize("base, instance, parameters, message", [
    ("cpd_W1", "vehicle", "n_substeps = 2147483647",
     "fmus.vehicle: parameter n_substeps = 2147483647 exceeds the maximum 1000 that vehicle (FMU Vehicle) declares"),
    ("cpd_W1", "waves", "n_strips = 2147483647",
     "fmus.waves: parameter n_strips = 2147483647 exceeds the maximum 100 that waves (FMU WaveField) declares"),
    ("ff_W1", "dswp", "record_length = 1e9",
     "fmus.dswp: parameter record_length = 1000000000.0 exceeds the maximum 3600.0 that dswp (FMU DSWP) declares"),
])
def test_a_parameter_beyond_its_bound_is_refused_before_any_fmu_is_loaded(tmp_path, fmu_dir, capsys, base,
                                                                          instance, parameters, message):
    """The issue's cases: the first hung the vehicle's initialisation, the others tried to
    allocate many GB."""
    path = scenario_with(tmp_path, base, instance, parameters)
    code = cli.main(["run", str(path), "--quiet", "--out", str(tmp_path / "out"), "--fmu-dir", str(fmu_dir)])
    assert code == 2
    assert f"error: {message}" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_every_integer_and_size_parameter_of_every_fmu_declares_its_bound(fmu_dir):
    """Seeds are bounded by their type (a 32-bit FMI Integer, orchestrator.scenario), choices
    by their items (the FMU's table of them), the rest by components/limits.py; the declared
    max is the constant's."""
    declared = {}
    for path in sorted(fmu_dir.glob("*.fmu")):
        md = read_model_description(str(path))
        choices = choice_items(path)
        for v in md.modelVariables:
            if (v.causality == "parameter" and v.type == "Integer" and not v.name.endswith("seed")
                    and v.name not in choices):
                assert v.max is not None, f"{path.name}: {v.name} has no max"
                declared[(md.coSimulation.modelIdentifier, v.name)] = int(v.max)
            if v.name == "record_length":
                declared[(md.coSimulation.modelIdentifier, v.name)] = float(v.max)
    assert declared[("Vehicle", "n_substeps")] == declared[("EKF", "n_substeps")] == limits.SUBSTEPS
    assert declared[("NMPC", "n_substeps")] == limits.NMPC_SUBSTEPS
    assert declared[("WaveField", "n_strips")] == declared[("DSWP", "n_strips")] == limits.STRIPS
    assert declared[("DSWP", "record_length")] == limits.RECORD_LENGTH
    assert declared[("CPD", "lag_steps")] == declared[("FF", "lag_steps")] == declared[("NMPC", "lag_steps")]
    assert len(declared) >= 14


@pytest.mark.parametrize("build, message", [
    (lambda: Vehicle(n_substeps=2 ** 31 - 1), "n_substeps must be <= 1000"),
    (lambda: WaveField(n_strips=2 ** 31 - 1), "n_strips must be <= 100"),
    (lambda: WaveField(n_components=limits.WAVE_COMPONENTS + 1), "n_components must be <= 4096"),
    (lambda: DSWP(record_length=1e9), "record_length must be <= 3600 s"),
    (lambda: DSWP(record_length=100.0, dt=0.001), "<= 36000 samples"),
    # within each bound alone, but a design matrix of 36000 x 2 x 16 x 0.45 x 3600 elements
    (lambda: LeastSquares(36_000, 0.1, 0.05, 0.5, oversampling=16), "more than 33554432 elements"),
])
def test_each_model_refuses_a_value_beyond_its_bound_before_it_allocates(build, message):
    """Refused before the work: no RK4 graph of 2^31 stages, no matrix of gigabytes."""
    with pytest.raises(ValueError, match=message):
        build()


def test_the_bounds_themselves_are_taken(fmu_dir):
    """The limit case: the maximum is a valid value (a cheap one of each kind)."""
    WaveField(n_strips=limits.STRIPS)
    ls = LeastSquares(6000, 0.1, 0.05, 0.5, oversampling=2)      # 10 min of record: well inside
    assert ls.omega.size * 2 * 6000 <= limits.LS_ELEMENTS
    assert np.isfinite(ls.components(np.sin(0.5 * np.arange(6000) * 0.1), 0.0)[0]).all()
