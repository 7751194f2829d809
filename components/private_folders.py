"""Folders that hold code to load (the NMPC's compiled libraries, a study worker's FMUs):
private to the user, and every file checked against its full SHA-256 before use.

Whoever can write such a folder, or replace it, puts code into every process that loads from
it. So (docs/reliability.md, "Security"):

* a folder is created with mode 0700 (its missing parents too);
* an existing folder is refused when it is not a folder, not the user's own, or group or
  others can write it; so is one below a folder that neither the user nor root owns, or
  that group or others can write without the sticky bit (they could rename the folder away
  and put their own in its place; ``/tmp`` has the sticky bit). Both the path as given and
  the one its symbolic links resolve to are checked;
* a refused folder is replaced, with a warning (``RuntimeWarning``), by the private fallback
  the caller names (``<tempdir>/wave-preview-nmpc-<uid>/...``), which is checked in turn;
  when that is refused too :class:`FolderRefused` says why for both.

Not covered: a process of the same user (it can write the user's files anyway), and a file
system mounted from a server that others administer.
"""
from __future__ import annotations

import hashlib
import os
import stat
import tempfile
import warnings
from pathlib import Path
from typing import Optional


class FolderRefused(OSError):
    """No private folder to keep code in (the message says why)."""


def sha256(path) -> str:
    """The SHA-256 of the file at ``path`` (hex), read whole."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def fallback_root() -> Path:
    """The user's private folder in the temporary directory."""
    return Path(tempfile.gettempdir()) / f"wave-preview-nmpc-{os.getuid()}"


def _own(st) -> bool:
    return not hasattr(os, "getuid") or st.st_uid == os.getuid()


def insecure(folder: Path) -> Optional[str]:
    """Why the existing ``folder`` must not hold code to load, or None (module docstring)."""
    folder = Path(folder)
    st = os.stat(folder)
    if not stat.S_ISDIR(st.st_mode):
        return "it is not a folder"
    if not _own(st):
        return f"it belongs to user id {st.st_uid}, not to this user ({os.getuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"group or others can write it (mode {stat.S_IMODE(st.st_mode):04o})"
    seen = set()
    for path in (Path(os.path.abspath(folder)), Path(os.path.realpath(folder))):
        for parent in path.parents:
            if parent in seen:
                continue
            seen.add(parent)
            pst = os.stat(parent)
            if not (_own(pst) or pst.st_uid == 0):
                return f"its parent folder {parent} belongs to user id {pst.st_uid}"
            if pst.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not pst.st_mode & stat.S_ISVTX:
                return (f"group or others can write its parent folder {parent} (mode "
                        f"{stat.S_IMODE(pst.st_mode):04o}, no sticky bit): they could put another folder "
                        f"in its place")
    return None


def make_private(folder: Path) -> None:
    """Create ``folder`` (and its missing parents) with mode 0700 if it does not exist."""
    folder = Path(folder)
    if folder.exists():
        return
    missing = [p for p in reversed(folder.parents) if not p.exists()] + [folder]
    for p in missing:
        try:
            p.mkdir(mode=0o700)
        except FileExistsError:
            pass


def private_folder(folder: Path, fallback: Path, what: str) -> Path:
    """``folder``, created private if missing; a folder refused by :func:`insecure` falls
    back to ``fallback`` with a warning naming ``what`` (module docstring). Raises
    :class:`FolderRefused` when neither can be used, ``OSError`` when ``folder`` cannot be
    made."""
    folder = Path(folder)
    make_private(folder)
    why = insecure(folder)
    if why is None:
        return folder
    other = Path(fallback)
    try:
        make_private(other)
        why_other = insecure(other)
    except OSError as e:
        raise FolderRefused(f"the {what} {folder} is refused ({why}) and the private fallback {other} "
                            f"cannot be made: {e}") from e
    if why_other is not None:
        raise FolderRefused(f"the {what} {folder} is refused ({why}) and so is {other} ({why_other})")
    warnings.warn(f"the {what} {folder} is refused ({why}): using the private folder {other}",
                  RuntimeWarning, stacklevel=3)
    return other
