"""The folders code is loaded from are private and their files verified (docs/reliability.md,
"Security"): a study worker's FMU cache refuses a folder others can write, never loads a
planted file of the right name and size, and the check covers the folders above."""
import hashlib
import json
import os
import shutil
import stat

import pytest

from components import private_folders
from orchestrator.study import worker


@pytest.fixture
def genuine(fmu_dir):
    blob = (fmu_dir / "CPD.fmu").read_bytes()
    return hashlib.sha256(blob).hexdigest(), blob


@pytest.fixture
def fallback(tmp_path, monkeypatch):
    root = tmp_path / "private-root"
    monkeypatch.setattr(private_folders, "fallback_root", lambda: root)
    return root / "fmus"


def planted_copy(blob: bytes) -> bytes:
    """Another user's file: the same size, one byte changed (a same-size CPD with other gains
    ran with status ok in the issue)."""
    data = bytearray(blob)
    data[len(data) // 2] ^= 0xFF
    return bytes(data)


def test_a_planted_same_size_fmu_in_a_world_writable_cache_is_never_used(tmp_path, monkeypatch, genuine, fallback):
    digest, blob = genuine
    shared = tmp_path / "shared-cache"
    shared.mkdir()
    os.chmod(shared, 0o777)                              # world-writable: anybody can plant
    (shared / f"{digest}.fmu").write_bytes(planted_copy(blob))
    monkeypatch.setenv(worker.FMU_CACHE_ENV, str(shared))
    notes = []
    path = worker.cached_fmu(digest, blob, notes)
    assert path == fallback / f"{digest}.fmu"
    assert private_folders.sha256(path) == digest
    assert stat.S_IMODE(fallback.stat().st_mode) == 0o700
    assert any(f"the FMU cache {shared} is refused (group or others can write it (mode 0777))" in n for n in notes)


def test_a_file_in_the_private_cache_that_is_not_its_fmu_is_replaced_and_said(tmp_path, monkeypatch, genuine):
    digest, blob = genuine
    monkeypatch.setenv(worker.FMU_CACHE_ENV, str(tmp_path / "cache"))
    first = worker.cached_fmu(digest, blob)
    assert stat.S_IMODE((tmp_path / "cache").stat().st_mode) == 0o700
    first.write_bytes(planted_copy(blob))               # same size: the old check took it
    notes = []
    again = worker.cached_fmu(digest, blob, notes)
    assert again == first and again.read_bytes() == blob
    assert notes == [f"the cached FMU {first} is not the FMU of that SHA-256 (planted, truncated or modified): "
                     f"replaced by the study's copy"]
    notes.clear()
    worker.cached_fmu(digest, blob, notes)              # verified: used as it is, nothing said
    assert notes == [] and not list((tmp_path / "cache").glob(".*.tmp"))


def test_a_task_whose_fmu_was_planted_carries_the_warning_to_the_client(tmp_path, monkeypatch, genuine):
    digest, blob = genuine
    monkeypatch.setenv(worker.FMU_CACHE_ENV, str(tmp_path / "cache"))
    worker.cached_fmu(digest, blob).write_bytes(planted_copy(blob))
    task = {"key": "k", "fmus": {"controller": "CPD"}, "data": {"fmus": {"controller": {"fmu": "CPD"}}}}
    notes = []
    job = worker.localise(task, {digest: blob}, {"CPD": digest}, notes)
    assert private_folders.sha256(job["data"]["fmus"]["controller"]["fmu"]) == digest
    assert len(notes) == 1 and "planted" in notes[0]


@pytest.mark.parametrize("mode, refused", [(0o777, True), (0o1777, False), (0o755, False)])
def test_a_private_folder_below_one_others_can_write_is_refused_unless_sticky(tmp_path, mode, refused):
    """Whoever can write the parent can rename the private folder away and put their own in
    its place, unless the parent has the sticky bit (as /tmp)."""
    parent = tmp_path / "parent"
    parent.mkdir()
    folder = parent / "cache"
    private_folders.make_private(folder)
    os.chmod(parent, mode)
    why = private_folders.insecure(folder)
    if refused:
        assert why == (f"group or others can write its parent folder {parent} (mode 0777, no sticky bit): "
                       f"they could put another folder in its place")
    else:
        assert why is None


def test_the_symbolic_links_target_is_checked_too(tmp_path):
    open_parent = tmp_path / "open"
    open_parent.mkdir()
    target = open_parent / "real"
    private_folders.make_private(target)
    os.chmod(open_parent, 0o777)
    link = tmp_path / "link"
    link.symlink_to(target)
    assert f"its parent folder {open_parent}" in private_folders.insecure(link)


def test_when_the_fallback_is_not_private_either_the_worker_says_why_for_both(tmp_path, monkeypatch, genuine, fallback):
    digest, blob = genuine
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)
    private_folders.make_private(fallback)
    os.chmod(fallback, 0o777)
    monkeypatch.setenv(worker.FMU_CACHE_ENV, str(shared))
    with pytest.raises(private_folders.FolderRefused, match=rf"the FMU cache {shared} is refused .* and so is {fallback}"):
        worker.cached_fmu(digest, blob)
    assert not list(shared.iterdir()) and not list(fallback.iterdir())
    shutil.rmtree(fallback)
