"""[sea] spectrum / spectrum_time / record: read when the scenario is parsed, bound to the
WaveField's parameters, refused with a named error before any FMU loads; a run of a measured
sea equals the run of the sea it was made from."""
import copy
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from components.fmi import build
from components.waves import tables
from components.waves.field import WaveField
from components.waves.spectrum import buoy_spectrum
from orchestrator import cli, keys
from orchestrator import scenario as sc
from orchestrator import ssp
from orchestrator.run import run

ROOT = Path(__file__).resolve().parents[2]
FF = tomllib.loads((ROOT / "examples" / "own_sea" / "ff_spectrum.toml").read_text())
WAVEFIELD = {"sea_state": "String", "spectrum": "String", "record_sea": "String", "wave_seed": "Integer",
             "water_depth": "Real", "second_order": "Boolean", "n_components": "Integer"}


def w2_csv(path: Path) -> Path:
    f, S = buoy_spectrum("W2")
    path.write_text("frequency [Hz],density [m^2/Hz]\n"
                    + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(f, S)) + "\n")
    return path


def ff(sea, stop=600.0, warmup=300.0, **fmu_params):
    data = copy.deepcopy(FF)
    data["sea"] = sea
    data["experiment"].update(stop=stop, warmup=warmup)
    for inst, params in fmu_params.items():
        data["fmus"][inst]["parameters"] = {**data["fmus"][inst].get("parameters", {}), **params}
    return data


def test_a_spectrum_is_read_at_parse_time_and_bound_to_the_wavefield(tmp_path):
    s = sc.parse(ff({"spectrum": "w2.csv", "seed": 4}), base_dir=w2_csv(tmp_path / "w2.csv").parent)
    assert s.measured.data.Hs == pytest.approx(3.256, abs=5e-4)
    values = sc.resolve_parameters(s, "waves", WAVEFIELD, "WaveField")
    assert values["sea_state"] == "spectrum" and values["wave_seed"] == 4
    f, S = tables.decode(values["spectrum"], 2, "spectrum", 128)
    np.testing.assert_array_equal(f, buoy_spectrum("W2")[0])
    np.testing.assert_array_equal(S, buoy_spectrum("W2")[1])
    # the DSWP declares none of these: it is not given the sea
    assert "spectrum" not in sc.resolve_parameters(s, "dswp", {"water_depth": "Real"}, "DSWP")


@pytest.mark.parametrize("sea, match", [
    ({"spectrum": "w2.csv", "state": "W1"}, "sea.spectrum and sea.state cannot both be given"),
    ({"spectrum": "w2.csv", "record": "r.csv"}, "alternatives"),
    ({"spectrum": "w2.csv", "scale_to_Hs": True}, "sea.spectrum and sea.scale_to_Hs"),
    ({"state": "W1", "spectrum_time": "2023-01-01 00:40"}, "spectrum_time picks a spectrum of sea.spectrum"),
    ({"spectrum": "w2.csv", "spectrum_time": "2023-01-01 00:40"}, "a CSV holds one"),
    ({"spectrum": "missing.csv"}, "sea.spectrum: file '.*missing.csv' does not exist"),
    ({"spectrum": 3}, "sea.spectrum must be a non-empty string"),
    ({"spektrum": "w2.csv"}, "unknown scenario key 'sea.spektrum'"),
])
def test_bad_sea_keys_are_scenario_errors(tmp_path, sea, match):
    w2_csv(tmp_path / "w2.csv")
    with pytest.raises(sc.ScenarioError, match=match):
        sc.parse(ff(sea), base_dir=tmp_path)


def test_every_sea_from_data_key_parses_and_is_kept():
    """The declared keys sea.spectrum, sea.spectrum_time, sea.record (orchestrator/keys.py),
    on the example files."""
    pytest.importorskip("wavespectra", reason='the buoy extra is not installed: pip install -e ".[buoy]"')
    data = ROOT / "examples" / "data"
    s = sc.parse(ff({"spectrum": "w2_ndbc.txt", "spectrum_time": "2023-01-01 02:40"}), base_dir=data)
    assert s.sea["spectrum_time"] == "2023-01-01 02:40" and s.measured.data.time == "2023-01-01 02:40"
    assert sc.parse(ff({"record": "w2_record.csv"}), base_dir=data).sea["record"] == "w2_record.csv"
    for path in ("sea.spectrum", "sea.spectrum_time", "sea.record"):
        assert path in keys.SCENARIO


def test_an_instance_parameter_contradicting_the_measured_sea_is_refused(tmp_path):
    w2_csv(tmp_path / "w2.csv")
    s = sc.parse(ff({"spectrum": "w2.csv"}, waves={"sea_state": "W1"}), base_dir=tmp_path)
    with pytest.raises(sc.ScenarioError, match=r"fmus.waves.parameters.sea_state = 'W1' contradicts sea.spectrum"):
        sc.resolve_parameters(s, "waves", WAVEFIELD, "WaveField")


def test_a_record_shorter_than_the_predictors_window_is_refused(tmp_path):
    t = np.arange(0.0, 50.0, 0.5)
    (tmp_path / "r.csv").write_text("time [s],elevation [m]\n" + "\n".join(f"{a},{np.sin(a)}" for a in t))
    with pytest.raises(sc.ScenarioError, match="the record spans 50 s, shorter than the predictor's window "
                                               "of 60 s"):
        sc.parse(ff({"record": "r.csv"}), base_dir=tmp_path)
    s = sc.parse(ff({"record": "r.csv"}, dswp={"record_length": 40.0}), base_dir=tmp_path)
    assert "sea: the record spans 50 s of the 600 s run: its sea repeats itself after t = 50 s" in s.measured.notes


def test_bad_data_exits_2_before_any_fmu_is_built_or_loaded(tmp_path, capsys):
    (tmp_path / "bad.csv").write_text("frequency [Hz],density [m^2/Hz]\n" + "\n".join(
        f"{0.05 + 0.01 * i},{-1.0 if i == 4 else 1.0}" for i in range(10)))
    # the WaveField is a missing FMU file: reached only after the sea is read
    text = (ROOT / "examples" / "own_sea" / "ff_spectrum.toml").read_text()
    text = text.replace('spectrum = "../data/w2_spectrum.csv"', 'spectrum = "bad.csv"').replace(
        'fmu = "WaveField"', 'fmu = "no_such_file.fmu"')
    (tmp_path / "s.toml").write_text(text)
    code = cli.main(["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert "error: sea.spectrum:" in err and "line 6: the density at 0.09 Hz is -1.0 m^2/Hz" in err
    assert "no_such_file" not in err and not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------- runs
FMUS = ("WaveField", "Vehicle", "EKF", "DSWP", "Reference", "FF")


@pytest.fixture(scope="module")
def fmu_dir():
    build.ensure_built(FMUS, None, log=None)
    return None   # the default folder, fmus/


def timeseries(outcome) -> np.ndarray:
    path = outcome.out_dir / "timeseries.csv"
    return np.loadtxt(path, delimiter=",", skiprows=1)


@pytest.mark.slow
def test_a_csv_of_w2_runs_byte_identical_to_w2(tmp_path, fmu_dir):
    w2_csv(tmp_path / "w2.csv")
    a = run(sc.parse(ff({"state": "W2", "seed": 5}, stop=80.0, warmup=40.0), default_name="w2"),
            out_dir=tmp_path / "a", fmu_dir=fmu_dir, figures=False)
    b = run(sc.parse(ff({"spectrum": "w2.csv", "seed": 5}, stop=80.0, warmup=40.0), default_name="csv",
                     base_dir=tmp_path), out_dir=tmp_path / "b", fmu_dir=fmu_dir, figures=False)
    assert a.ok and b.ok, (a.result.message, b.result.message)
    assert (tmp_path / "a" / "timeseries.csv").read_bytes() == (tmp_path / "b" / "timeseries.csv").read_bytes()
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["sea"]["kind"] == "spectrum" and summary["sea"]["Tp_s"] == pytest.approx(9.52, abs=0.005)
    assert summary["fmus"]["waves"]["parameters"]["sea_state"] == "spectrum"


@pytest.mark.slow
def test_the_run_of_a_record_equals_the_run_of_the_sea_it_was_recorded_from(tmp_path, fmu_dir):
    """A linear JONSWAP sea whose 36 frequencies lie on the DFT grid of the 80 s run
    (0.0625 to 0.5 Hz by 1/80 Hz), recorded at the buoy at 10 Hz: the record's fitted sea
    recovers it, and the run in it equals the run in the sea itself."""
    sea = {"state": "JONSWAP", "seed": 4}
    params = {"Hs": 2.5, "Tp": 8.0, "n_components": 36, "second_order": False}
    truth = WaveField(sea_state="JONSWAP", wave_seed=4, **params).waves
    t = np.arange(0, 1200) / 10.0
    (tmp_path / "r.csv").write_text("time [s],elevation [m]\n"
                                    + "\n".join(f"{float(a)!r},{float(z)!r}" for a, z in zip(t, truth.elevation(0.0, t))))
    a = run(sc.parse(ff(sea, stop=80.0, warmup=40.0, waves=params), default_name="sea"),
            out_dir=tmp_path / "a", fmu_dir=fmu_dir, figures=False)
    rec = sc.parse(ff({"record": "r.csv"}, stop=80.0, warmup=40.0), default_name="record", base_dir=tmp_path)
    fit = rec.measured.data
    keep = fit.amplitude > 1e-9
    np.testing.assert_allclose(fit.frequency[keep], truth.frequency, rtol=1e-12)
    np.testing.assert_allclose(fit.amplitude[keep], truth.amplitude, rtol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (fit.phase[keep] - truth.phase))), 0.0, atol=1e-9)
    assert fit.residual < 1e-12
    b = run(rec, out_dir=tmp_path / "b", fmu_dir=fmu_dir, figures=False)
    assert a.ok and b.ok, (a.result.message, b.result.message)
    ta, tb = timeseries(a), timeseries(b)
    assert ta.shape == tb.shape
    np.testing.assert_allclose(tb, ta, rtol=0.0, atol=1e-8)
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["sea"]["method"].startswith("least squares on the record's DFT frequencies")
    assert summary["sea"]["residual"] < 1e-12
    # As an SSP archive the scenario carries its sea (no file): the archive's run is the same run.
    ssp.export(rec, tmp_path / "record.ssp", fmu_dir=fmu_dir)
    (tmp_path / "x").mkdir()
    c = run(ssp.load(tmp_path / "record.ssp", tmp_path / "x"), out_dir=tmp_path / "c", figures=False)
    assert c.ok, c.result.message
    assert (tmp_path / "c" / "timeseries.csv").read_bytes() == (tmp_path / "b" / "timeseries.csv").read_bytes()
