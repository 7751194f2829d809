"""Every command line ends quietly when its reader goes away (``... | head``): exit status
128 + SIGPIPE and nothing on stderr (orchestrator.pipes)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator import pipes

ROOT = Path(__file__).resolve().parents[2]


def _closed_pipe_run(args):
    """Run ``python -m args`` with stdout a pipe whose reading end is already closed."""
    r, w = os.pipe()
    os.close(r)
    try:
        return subprocess.run([sys.executable, "-m", *args], stdout=w, stderr=subprocess.PIPE, text=True,
                              cwd=ROOT, timeout=120)
    finally:
        os.close(w)


def _empty_study(folder: Path) -> Path:
    """A study folder with no runs: enough for the report to write its files and list them."""
    folder.mkdir()
    (folder / "study.json").write_text(json.dumps(
        {"name": "empty", "description": "", "cases": ["W1"], "seeds": 1, "wave_seed": 1, "noise_seed": 2,
         "workers": 1, "controllers": {"cpd": {"scenario": "cpd_{case}.toml", "label": "C-PD"}},
         "compare": [], "figures": {}, "wall_s": 0.0, "runs": []}))
    return folder


@pytest.mark.parametrize("command", [["orchestrator", "list"], ["fmus", "list"], ["orchestrator.report", "STUDY",
                                                                                 "--no-figures"]])
def test_a_closed_output_pipe_ends_the_command_quietly(command, tmp_path):
    command = [str(_empty_study(tmp_path / "study")) if c == "STUDY" else c for c in command]
    proc = _closed_pipe_run(command)
    assert (proc.returncode, proc.stderr) == (pipes.EXIT_CLOSED_PIPE, "")


def test_describe_into_a_closed_pipe(toy_fmus):
    proc = _closed_pipe_run(["orchestrator", "describe", str(toy_fmus["Probe"]), "--all"])
    assert (proc.returncode, proc.stderr) == (141, "")


def test_help_into_a_closed_pipe_is_quiet():
    """The study command writes to stdout only after a study; its --help: argparse drops a
    failed write itself (so the status stays 0), and nothing may reach stderr at the exit's
    flush either."""
    proc = _closed_pipe_run(["orchestrator.study", "--help"])
    assert proc.returncode in (0, pipes.EXIT_CLOSED_PIPE) and proc.stderr == ""


def test_a_broken_pipe_that_is_not_stdout_is_an_error(tmp_path, monkeypatch):
    """stdout a regular file: a BrokenPipeError from elsewhere (a socket, a child's pipe)
    propagates instead of being taken for the reader leaving."""
    with open(tmp_path / "out.txt", "w") as f:
        monkeypatch.setattr(sys, "stdout", f)

        def main():
            print("written")
            raise BrokenPipeError(32, "Broken pipe")

        with pytest.raises(BrokenPipeError):
            pipes.run_main(main)
    assert (tmp_path / "out.txt").read_text() == "written\n"


def test_the_exit_status_of_main_and_of_argparse_passes_through(capsys):
    assert pipes.run_main(lambda: 3) == 3

    def usage_error():
        raise SystemExit(2)

    assert pipes.run_main(usage_error) == 2
