"""``plot`` and ``compare`` on synthetic run folders (no simulation) whose signals have known
answers: a sinusoidal tracking error of amplitude A sampled over whole periods (RMSE from
the discrete sum of sin^2), a constant control (power from the T200 datasheet and the
thruster layout, written out here), and a preview that is the truth shifted by its
look-ahead plus a known offset (so a misaligned row shows). The real runs:
tests/orchestrator/test_plot_compare_runs.py."""
import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from components.parameters import TABLE_II
from orchestrator import cli, compare, figures

H = 0.1
STOP, WARMUP = 20.0, 10.0
PERIOD = 2.0                       # s: the window holds 5 whole periods, 100 steps
AMPLITUDE = {"x": 0.2, "depth": 0.1, "theta": 0.05}
MU = (0.3, -0.2, 0.1)
OFFSET = {0: 0.0, 10: 0.5, 20: 1.5}     # preview row j: truth(t + j h) + offset, N
LOAD = 10.0                        # N, amplitude of the true X_E
# T200 at 16 V: 5.25 kgf of thrust at 390 W, electrical power ~ |T|^1.5
T200_C = 390.0 / (5.25 * 9.80665) ** 1.5


def _signal(t):
    w = 2 * math.pi / PERIOD
    return {"x": AMPLITUDE["x"] * np.sin(w * t), "depth": AMPLITUDE["depth"] * np.cos(w * t),
            "theta": AMPLITUDE["theta"] * np.sin(w * t)}


def write_run(folder: Path, name="synthetic", window=(WARMUP, STOP), status="ok", events=(), metrics=None,
              controller="NMPC") -> Path:
    """A run folder as the recorder writes it (timeseries.csv, summary.json)."""
    folder.mkdir(parents=True)
    t = np.round(np.arange(0, round(STOP / H) + 1) * H, 10)
    err = _signal(t)
    cols = {"time": t}
    for lab, ref in (("x", 50.0), ("depth", 8.0), ("theta", 0.0)):
        cols[f"vehicle.eta.{lab}"] = ref + err[lab]
        cols[f"reference.x_ref.{lab}"] = np.full_like(t, ref)
    for lab, v in zip(("surge", "heave", "pitch"), MU):
        cols[f"controller.mu.{lab}"] = np.full_like(t, v)
    w = 2 * math.pi / 3.0
    for lab, scale in (("X", 1.0), ("Z", 2.0), ("M", 0.01)):
        cols[f"waves.tau_E.{lab}"] = scale * LOAD * np.sin(w * t)
    cols["waves.zeta_buoy.value"] = np.sin(w * (t + 5.0))
    cols["waves.zeta_vehicle.value"] = np.sin(w * t)
    for j, off in OFFSET.items():
        for lab, scale in (("X", 1.0), ("Z", 2.0), ("M", 0.01)):
            cols[f"dswp.tau_pred[{j}].{lab}"] = scale * LOAD * np.sin(w * (t + j * H)) + off * scale
    names = list(cols)
    with open(folder / "timeseries.csv", "w") as f:
        f.write(",".join(names) + "\n")
        np.savetxt(f, np.column_stack([cols[n] for n in names]), fmt="%.17g", delimiter=",")
    summary = {"name": name, "status": status, "failed_time": 12.3 if status != "ok" else None,
               "scenario": {"sea": {"state": "W2", "seed": 7}, "geometry": {"buoy_distance": 50.0},
                            "connections": [{"from": "waves.tau_E", "to": "vehicle.tau_E"}]},
               "seeds": {"sea.seed": 7, "noise.seed": 8},
               "experiment": {"start": 0.0, "stop": window[1], "step": H, "warmup": window[0]},
               "files": {"timeseries": "timeseries.csv"},
               "fmus": {"controller": {"model_identifier": controller, "parameters": {}},
                        "dswp": {"model_identifier": "DSWP", "parameters": {"dt": H}}},
               "metrics": metrics or {"window": list(window)}, "outcome": "completed", "events": list(events)}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


@pytest.fixture
def drawn(monkeypatch):
    """name -> the Figure each drawing function made (also still saved)."""
    figs = {}
    save = figures.save

    def keep(fig, path):
        figs[Path(path).stem] = fig
        return save(fig, path)

    monkeypatch.setattr(figures, "save", keep)
    return figs


def test_plot_draws_every_figure_titled_with_name_sea_controller_and_seeds(tmp_path, drawn, capsys):
    run = write_run(tmp_path / "run")
    assert cli.main(["plot", str(run), "--out", str(tmp_path / "figs")]) == 0
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == sorted(figures.NAMES)
    for name, fig in drawn.items():
        title = fig._suptitle.get_text()
        assert "synthetic: sea W2, NMPC, seeds sea 7, noise 8" in title, name
        for ax in fig.axes:
            assert ax.get_ylabel() and ax.lines, (name, ax.get_title(loc="left"))


def test_error_panels_give_the_rmse_of_the_sampled_sinusoid(tmp_path, drawn):
    run = figures.load(write_run(tmp_path / "run"))
    figures.errors(run, tmp_path / "errors.png")
    axes = drawn["errors"].axes
    # 101 samples of the window: 100 cover 5 whole periods (sum of sin^2 = 50, of cos^2 = 50),
    # the last adds sin^2 = 0 or cos^2 = 1
    expected = {"surge": AMPLITUDE["x"] * math.sqrt(50 / 101), "heave": AMPLITUDE["depth"] * math.sqrt(51 / 101),
                "pitch": math.degrees(AMPLITUDE["theta"]) * math.sqrt(50 / 101)}
    for ax, dof in zip(axes, ("surge", "heave", "pitch")):
        assert ax.get_title(loc="left").startswith(f"{dof}: RMSE {expected[dof]:.3g} ")
        assert len(ax.lines[0].get_xdata()) == 101


def test_thrust_figure_gives_the_power_of_the_constant_control(tmp_path, drawn):
    run = figures.load(write_run(tmp_path / "run"))
    figures.thrust(run, tmp_path / "thrust.png")
    mu_x, mu_z, mu_t = MU
    T = TABLE_II.T_max   # four horizontal thrusters mu_x T, the vertical pairs T (mu_z +- mu_theta)
    p = T200_C * (4 * abs(mu_x * T) ** 1.5 + 2 * abs(T * (mu_z + mu_t)) ** 1.5 + 2 * abs(T * (mu_z - mu_t)) ** 1.5)
    power_ax = drawn["thrust"].axes[1]
    assert power_ax.get_title(loc="left").endswith(f"mean {p:.1f} W")
    assert np.allclose(power_ax.lines[0].get_ydata(), p, rtol=1e-9)
    assert len(power_ax.lines[0].get_xdata()) == 100       # the held samples [warmup, stop)
    assert [line.get_label() for line in drawn["thrust"].axes[0].lines] == ["mu surge", "mu heave", "mu pitch"]


def test_preview_lines_are_the_rows_shifted_by_their_look_ahead(tmp_path, drawn):
    run = figures.load(write_run(tmp_path / "run"))
    figures.preview(run, tmp_path / "preview.png")
    ax = drawn["preview"].axes[0]                           # X_E
    truth, *previews = ax.lines
    assert truth.get_label() == "truth (waves.tau_E.X)"
    t_true, y_true = truth.get_xdata(), truth.get_ydata()
    window = run.window()
    std = float(np.std(run.columns["waves.tau_E.X"][window]))
    for line, (j, offset) in zip(previews, OFFSET.items()):
        # the prediction made at t - j h for t, drawn at t: the truth plus the offset
        assert np.array_equal(line.get_xdata(), t_true)
        assert np.allclose(line.get_ydata(), y_true + offset, atol=1e-9)
        assert line.get_label() == f"{j * H:g} s ahead: error {offset / std:.3f}"
    assert len(drawn["preview"].axes) == 3                  # X, Z, M (no zeta_pred recorded)


def test_without_the_preview_rows_plot_says_which_recording_gives_them(tmp_path):
    run = write_run(tmp_path / "run")
    header, *rows = (run / "timeseries.csv").read_text().splitlines()
    keep = [i for i, n in enumerate(header.split(",")) if "[10]" not in n and "[20]" not in n]
    (run / "timeseries.csv").write_text("\n".join(",".join(r.split(",")[i] for i in keep)
                                                  for r in [header] + rows) + "\n")
    note = figures.preview_note(figures.load(run))
    assert 'no 1 s, 2 s look-ahead recorded; run with --record "dswp.tau_pred[10]" --record ' \
           '"dswp.tau_pred[20]"' in note
    assert [L for L, *_ in figures.preview_series(figures.load(run))[0][2]] == [0.0]


def test_plot_refuses_what_is_not_a_finished_run(tmp_path, capsys):
    assert cli.main(["plot", str(tmp_path)]) == 2
    assert "not a run's results folder (no summary.json)" in capsys.readouterr().err
    (tmp_path / "study.json").write_text("{}")
    assert cli.main(["plot", str(tmp_path)]) == 2
    assert "is a study folder" in capsys.readouterr().err


def _metrics(scale, window=(WARMUP, STOP)):
    dof = {"rmse": 0.1 * scale, "max_error": 0.3 * scale}
    return {"window": list(window), "surge": dof, "heave": dict(dof),
            "pitch": {**dof, "rmse_deg": math.degrees(0.1 * scale), "max_error_deg": math.degrees(0.3 * scale)},
            "power": {"mean_W": 100.0 * scale}}


def test_compare_gives_each_quantity_with_its_change_against_the_first_run(tmp_path, capsys):
    a = write_run(tmp_path / "a", "base", metrics=_metrics(1.0))
    b = write_run(tmp_path / "b", "half", metrics=_metrics(0.5), events=[{"kind": "tumble", "time": 14.2}])
    c = write_run(tmp_path / "c", "broken", status="failed", metrics=_metrics(2.0))
    out = tmp_path / "cmp.csv"
    assert cli.main(["compare", str(a), str(b), str(c), "--csv", str(out)]) == 0
    text = capsys.readouterr().out
    assert "changes against base" in text and "-50.0 %" in text and "+100.0 %" in text
    with open(out) as f:
        rows = list(csv.DictReader(f))
    assert [r["outcome"] for r in rows] == ["completed", "tumble at 14.2 s", "failed at 12.3 s"]
    assert rows[0]["surge_rmse_change_pct"] == ""
    assert float(rows[1]["pitch_rmse_deg"]) == pytest.approx(math.degrees(0.05), rel=1e-12)
    for key in ("surge_rmse", "heave_max", "power"):
        unit = {"surge_rmse": "m", "heave_max": "m", "power": "W"}[key]
        assert float(rows[1][f"{key}_change_pct"]) == pytest.approx(-50.0, rel=1e-12)
        assert float(rows[2][f"{key}_change_pct"]) == pytest.approx(100.0, rel=1e-12)
        assert float(rows[2][f"{key}_{unit}"]) == 2 * float(rows[0][f"{key}_{unit}"])


def test_compare_overlays_the_errors_of_every_run(tmp_path, drawn):
    a = write_run(tmp_path / "a", "first")
    b = write_run(tmp_path / "b", "second")
    compare.overlay([compare.load(a), compare.load(b)], tmp_path / "overlay.png")
    fig = drawn["overlay"]
    assert "first, second" in fig._suptitle.get_text()
    for ax, label in zip(fig.axes, ("surge error (m)", "heave error (m)", "pitch error (deg)")):
        assert ax.get_ylabel() == label
        assert [line.get_label() for line in ax.lines][:2] == [
            "first: sea W2, NMPC, seeds sea 7, noise 8", "second: sea W2, NMPC, seeds sea 7, noise 8"]


def test_compare_refuses_runs_whose_mission_windows_differ_naming_both(tmp_path, capsys):
    a = write_run(tmp_path / "long", "long", window=(10.0, 20.0))
    b = write_run(tmp_path / "short", "short", window=(12.0, 20.0), metrics={"window": [12.0, 20.0]})
    assert cli.main(["compare", str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert f"long ({a}) has [10, 20] s" in err and f"short ({b}) [12, 20] s" in err


def test_run_record_adds_columns_to_the_scenarios_own(tmp_path, toy_fmus, capsys):
    from .helpers import scenario_text, write_scenario

    path = write_scenario(tmp_path, scenario_text({"a": toy_fmus["Probe"]}, extra='[output]\nrecord = ["a.y"]'))
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--record", "a.s",
                     "--record", "a.clock"]) == 0
    header = (tmp_path / "out" / "timeseries.csv").read_text().splitlines()[0]
    assert header == "time,a.y.a,a.y.b,a.s.a,a.s.b,a.clock.v"
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["scenario"]["output"]["record"] == \
        ["a.y", "a.s", "a.clock"]
    assert cli.main(["run", str(path), "--out", str(tmp_path / "bad"), "--quiet", "--record", "a.nothing"]) == 2
    assert "output.record[1] (a.nothing)" in capsys.readouterr().err


def test_a_killed_runs_partial_rows_are_drawn_with_a_note(tmp_path, capsys):
    """A killed run leaves timeseries.partial.csv beside a summary saying "running" (no
    experiment yet): plot draws what there is, over the whole record, and says so."""
    run = write_run(tmp_path / "run")
    (run / "timeseries.csv").rename(run / "timeseries.partial.csv")
    (run / "summary.json").write_text(json.dumps({"name": "killed", "status": "running", "pid": 1}))
    assert cli.main(["plot", str(run)]) == 0
    captured = capsys.readouterr()
    assert "timeseries.partial.csv: the run did not finish (running); drawn up to its last row" in captured.err
    assert (run / "errors.png").is_file() and (run / "trajectory.png").is_file()
    assert cli.main(["compare", str(run), str(run)]) == 2
    assert "the run has not finished" in capsys.readouterr().err
