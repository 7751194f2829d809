"""Archives within limits and FMUs that start from any folder (docs/reliability.md,
"Security" and "Disks and folders"): zip bombs made here, a corrupt entry, a TMPDIR too long,
too small or with a non-ASCII name; the FMUs in plain FMPy too."""
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from orchestrator import archives, cli, ssp
from tests.orchestrator.helpers import scenario_text, write_scenario

from .conftest import ROOT


def copy_with(src, dest, extra=(), replace=None, drop=()):
    """The archive ``src`` as ``dest`` with ``extra`` (name, bytes) entries added, entries
    replaced (name -> bytes) or dropped."""
    replace = replace or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if info.filename not in drop:
                zout.writestr(info.filename, replace.get(info.filename, zin.read(info)))
        for name, data in extra:
            zout.writestr(name, data)
    return Path(dest)


def run_cli(tmp_path, fmu, capsys):
    path = write_scenario(tmp_path, scenario_text({"a": str(fmu)}))
    code = cli.main(["run", str(path), "--quiet", "--out", str(tmp_path / "out")])
    return code, capsys.readouterr().err


def test_a_zip_bomb_fmu_is_refused_before_anything_is_read(tmp_path, probe, capsys):
    """20 MB of zeros packed into 20 kB (1000 to 1): the issue's 1.8 MB FMU unpacked 1.4 GB."""
    bomb = copy_with(probe, tmp_path / "bomb.fmu", extra=[("resources/data.bin", bytes(20 * 2 ** 20))])
    code, err = run_cli(tmp_path, bomb, capsys)
    assert code == 2
    assert f"error: fmus.a: {bomb}: entry 'resources/data.bin' is compressed " in err
    assert "more than the limit of 400 to 1: refused as a zip bomb (raise WAVE_NMPC_ARCHIVE_MAX_RATIO" in err
    assert not (tmp_path / "out").exists()


def test_an_archive_beyond_the_size_or_entry_limit_is_refused_and_the_limit_can_be_raised(tmp_path, probe,
                                                                                            capsys, monkeypatch):
    monkeypatch.setenv("WAVE_NMPC_ARCHIVE_MAX_MB", "0.5")        # the probe unpacks to about 1 MB
    code, err = run_cli(tmp_path, probe, capsys)
    assert code == 2 and "MB, more than the limit of 0.5 MB (raise WAVE_NMPC_ARCHIVE_MAX_MB if it is trusted)" in err
    monkeypatch.delenv("WAVE_NMPC_ARCHIVE_MAX_MB")
    many = copy_with(probe, tmp_path / "many.fmu", extra=[(f"resources/f{i}", b"") for i in range(10_001)])
    with pytest.raises(archives.ArchiveError, match="entries, more than the limit of 10000 "
                                                    r"\(raise WAVE_NMPC_ARCHIVE_MAX_ENTRIES"):
        archives.check(many, "many.fmu")
    monkeypatch.setenv("WAVE_NMPC_ARCHIVE_MAX_ENTRIES", "20000")
    assert len(archives.check(many, "many.fmu")) > 10_001
    monkeypatch.setenv("WAVE_NMPC_ARCHIVE_MAX_ENTRIES", "lots")
    assert run_cli(tmp_path, probe, capsys) == (2, "error: WAVE_NMPC_ARCHIVE_MAX_ENTRIES='lots': must be a "
                                                   "positive number\n")


def test_a_zip_bomb_ssp_is_refused(tmp_path):
    bomb = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(ssp.SSD_NAME, "<not read>")
        z.writestr("resources/data.bin", bytes(20 * 2 ** 20))
    (tmp_path / "work").mkdir()
    with pytest.raises(ssp.SspError, match=rf"^{bomb}: the archive is compressed 1\d\d\d to 1 .* refused as a zip bomb"):
        ssp.load(bomb, tmp_path / "work")
    assert list((tmp_path / "work").iterdir()) == []


@pytest.mark.parametrize("stored", [True, False])
def test_an_fmu_with_a_bad_crc_is_a_named_error_not_a_traceback(tmp_path, probe, capsys, stored):
    """One byte changed in an entry's data: a stored entry fails its CRC-32, a deflated one
    its decompression."""
    bad = tmp_path / "bad.fmu"
    name = "resources/requirements.txt"
    with zipfile.ZipFile(probe) as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info),
                          compress_type=zipfile.ZIP_STORED if stored and info.filename == name else zipfile.ZIP_DEFLATED)
    data = bytearray(bad.read_bytes())
    with zipfile.ZipFile(bad) as z:
        info = z.getinfo(name)
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    data[start + info.compress_size // 2] ^= 0x55            # inside its data
    bad.write_bytes(bytes(data))
    code, err = run_cli(tmp_path, bad, capsys)
    assert code == 2 and "Traceback" not in err
    assert f"error: {bad} is a corrupt FMU (zip) archive: " in err
    assert ("Bad CRC-32 for file 'resources/requirements.txt'" if stored else "while decompressing data") in err
    assert not (tmp_path / "out").exists()


def run_process(tmp_path, fmu, tmp):
    """``python -m orchestrator run`` of a scenario of ``fmu`` with TMPDIR = ``tmp`` (a fresh
    process: this one has its extraction folder already)."""
    path = write_scenario(tmp_path, scenario_text({"a": str(fmu)}))
    return subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--quiet", "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "TMPDIR": str(tmp)}, timeout=300)


@pytest.mark.slow
def test_a_tmpdir_too_long_for_the_fmus_paths_says_to_shorten_it(tmp_path, probe):
    """About 4000 characters: the folder itself can be made, the FMU's files in it not."""
    long = tmp_path
    while len(str(long)) < 4030:
        long = long / ("d" * min(200, 4030 - len(str(long)) - 1))
    long.mkdir(parents=True)
    proc = run_process(tmp_path, probe, long)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert "beyond this file system's limit of 4095 (names 255); set TMPDIR to a shorter path" in proc.stderr
    assert not (tmp_path / "out").exists() and list(long.iterdir()) == []


@pytest.mark.slow
def test_a_tmpdir_without_room_for_the_fmus_says_so(tmp_path, probe, tmpfs):
    disk = tmpfs("512k")
    proc = run_process(tmp_path, probe, disk)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert "MB are free; free some space or set TMPDIR to another disk" in proc.stderr
    assert not (tmp_path / "out").exists() and list(disk.iterdir()) == []


NON_ASCII = "tmp-é-ß-水"

FMPY_ALONE = """
import sys
from fmpy import simulate_fmu
r = simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=0.1)
print(len(r), float(r["x_ref.x"][0]))
"""


@pytest.mark.slow
@pytest.mark.parametrize("tmp_name", [NON_ASCII, "with space", "percent%41"])
def test_the_fmus_start_from_a_non_ascii_tmpdir_in_plain_fmpy(tmp_path, fmu_dir, tmp_name):
    """FMPy alone extracts into TMPDIR and passes the resource folder as a percent-encoded
    URI ("%C3%A9"): pythonfmu 0.7 crashed there (rc 139) in every host."""
    tmp = tmp_path / tmp_name
    tmp.mkdir()
    proc = subprocess.run([sys.executable, "-c", FMPY_ALONE, str(fmu_dir / "Reference.fmu")], capture_output=True,
                          text=True, env={**os.environ, "TMPDIR": str(tmp)}, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[0] == "11"


@pytest.mark.slow
def test_the_master_runs_from_a_non_ascii_tmpdir(tmp_path, probe):
    tmp = tmp_path / NON_ASCII
    tmp.mkdir()
    proc = run_process(tmp_path, probe, tmp)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] == "ok"
    assert list(tmp.iterdir()) == []


@pytest.mark.slow
def test_a_pythonfmu_fmu_without_the_fix_is_refused_by_name_not_a_crash(tmp_path, probe):
    """A pythonfmu FMU built elsewhere (its binary the bare wrapper) cannot start from such
    a path in any host; the master says so instead of crashing in fmi2Instantiate."""
    with zipfile.ZipFile(probe) as z:
        wrapper = z.read("binaries/linux64/libpythonfmu-export.so")
    bare = copy_with(probe, tmp_path / "Probe.fmu", replace={"binaries/linux64/Probe.so": wrapper},
                     drop=("binaries/linux64/libpythonfmu-export.so",))
    tmp = tmp_path / NON_ASCII
    tmp.mkdir()
    proc = run_process(tmp_path, bare, tmp)
    assert proc.returncode == 2, proc.stderr
    assert "it is a pythonfmu 0.7 FMU, which cannot start from a path that needs percent-encoding" in proc.stderr
    assert "set TMPDIR to a plain ASCII path" in proc.stderr


def test_the_limits_cover_our_own_archives_with_a_margin(fmu_dir):
    """The defaults against the project's FMUs: the measured figures of the module's
    docstring, and a margin of at least 100 on size and entries, 5 on the ratio."""
    for path in sorted(fmu_dir.glob("*.fmu")):
        infos = archives.check(path, path.name)
        total = sum(i.file_size for i in infos)
        worst = max(i.file_size / max(1, i.compress_size) for i in infos)
        assert total * 100 < archives.MAX_BYTES and len(infos) * 100 < archives.MAX_ENTRIES
        assert worst * 5 < archives.MAX_RATIO, (path.name, worst)
