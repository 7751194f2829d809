"""FMU and SSP archives, read and extracted within limits (docs/reliability.md, "Security").

An archive is checked before anything of it is read or extracted:

* entry names: none absolute, with a drive letter, a backslash or a ``..`` component (it
  would land outside its folder);
* at most :data:`MAX_ENTRIES` entries, :data:`MAX_BYTES` bytes uncompressed in all, and a
  compression ratio (uncompressed / compressed) of at most :data:`MAX_RATIO`, over the
  whole archive and for every entry of more than 1 MB: a small file that unpacks to
  gigabytes (a zip bomb) is refused. The defaults are our own archives times a margin
  (measured: an FMU of this project is 0.25-0.36 MB holding 0.8-1.7 MB in 29-58 entries,
  ratio 3-5.4 in all and 52 at most for one entry, the DSWP's model description; the SSP of
  the NMPC loop holds 2.2 MB in 13 entries, ratio 1.2 in all, 24 at most). Each is
  overridable by an environment variable (:data:`ENV`), for a foreign FMU that is
  legitimately larger;
* the folder it is extracted to must be encodable in the file system's encoding, and every
  entry's path in it short enough (``PC_PATH_MAX``, ``PC_NAME_MAX``); there must be room for
  the declared size. Each failure names what to change (``TMPDIR``, the limit's variable).

Extraction reads each entry through ``zipfile`` (bounded by its declared size, checked
against its CRC), so a lying header ends in an error, never in more bytes. Every failure is
an :class:`ArchiveError` (a scenario error: exit 2, before any step).
"""
from __future__ import annotations

import errno
import os
import re
import shutil
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import List

from .scenario import ScenarioError

MAX_BYTES = 256 * 2 ** 20         # 150 x our largest FMU's 1.7 MB
MAX_ENTRIES = 10_000              # 170 x our FMUs' 58 at most
MAX_RATIO = 400.0                 # 7.6 x our largest entry's 52 (deflate reaches about 1000)
_RATIO_FROM = 2 ** 20             # entries smaller than this may compress better (short text)
ENV = {"bytes": "WAVE_NMPC_ARCHIVE_MAX_MB", "entries": "WAVE_NMPC_ARCHIVE_MAX_ENTRIES",
       "ratio": "WAVE_NMPC_ARCHIVE_MAX_RATIO"}


class ArchiveError(ScenarioError):
    """An archive refused or not extractable (the message says what to change)."""


@dataclass(frozen=True)
class Limits:
    bytes: int = MAX_BYTES
    entries: int = MAX_ENTRIES
    ratio: float = MAX_RATIO


def limits() -> Limits:
    """The limits in force: the defaults, or the environment's (:data:`ENV`)."""
    values = {}
    for key, var in ENV.items():
        text = os.environ.get(var)
        if not text:
            continue
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not value > 0 or value == float("inf"):
            raise ArchiveError(f"{var}={text!r}: must be a positive number")
        values[key] = int(value * 2 ** 20) if key == "bytes" else (int(value) if key == "entries" else value)
    return Limits(**values)


def _megabytes(n: int) -> str:
    return f"{n / 2 ** 20:.3g} MB"


def check(path, label: str, kind: str = "FMU") -> List[zipfile.ZipInfo]:
    """The entries of the ``kind`` archive at ``path`` (``label`` names it in messages), once
    its names, count, size and ratios are within :func:`limits`; else :class:`ArchiveError`."""
    lim = limits()
    try:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
        raise ArchiveError(f"{label} is not a readable {kind} (zip) archive: {exc}") from None
    for info in infos:
        name = info.filename
        if name.startswith("/") or "\\" in name or re.match(r"^[A-Za-z]:", name) or ".." in name.split("/"):
            raise ArchiveError(f"{label} is a malformed {kind} archive: entry {name!r} is absolute, has a "
                               f"backslash or a '..' component")
    if len(infos) > lim.entries:
        raise ArchiveError(f"{label} has {len(infos)} entries, more than the limit of {lim.entries} "
                           f"(raise {ENV['entries']} if it is trusted)")
    total = sum(i.file_size for i in infos)
    packed = sum(i.compress_size for i in infos)
    if total > lim.bytes:
        raise ArchiveError(f"{label} unpacks to {_megabytes(total)}, more than the limit of "
                           f"{_megabytes(lim.bytes)} (raise {ENV['bytes']} if it is trusted)")
    worst = max((i for i in infos if i.file_size > _RATIO_FROM),
                key=lambda i: i.file_size / max(1, i.compress_size), default=None)
    for what, size, compressed in ([("the archive", total, packed)] if total > _RATIO_FROM else []) + (
            [(f"entry {worst.filename!r}", worst.file_size, worst.compress_size)] if worst else []):
        ratio = size / max(1, compressed)
        if ratio > lim.ratio:
            raise ArchiveError(f"{label}: {what} is compressed {ratio:.0f} to 1 ({_megabytes(compressed)} "
                               f"unpacking to {_megabytes(size)}), more than the limit of {lim.ratio:g} to 1: "
                               f"refused as a zip bomb (raise {ENV['ratio']} if it is trusted)")
    return infos


def check_destination(dest: Path, infos: List[zipfile.ZipInfo], label: str) -> None:
    """``dest`` (a child of an existing folder) can take the archive's entries: encodable,
    short enough, with room (module docstring)."""
    try:
        encoded = os.fsencode(str(dest))
    except UnicodeError as exc:
        raise ArchiveError(f"cannot extract {label} into {dest!r}: the path cannot be encoded for the file "
                           f"system ({exc.reason}); set TMPDIR to a folder with a plainer name") from None
    parent = dest.parent
    try:
        path_max = os.pathconf(parent, "PC_PATH_MAX")
        name_max = os.pathconf(parent, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        path_max, name_max = 4096, 255
    for info in infos:
        try:
            parts = [os.fsencode(p) for p in info.filename.split("/") if p]
        except UnicodeError:
            raise ArchiveError(f"{label}: entry {info.filename!r} cannot be encoded for the file system") from None
        full = len(encoded) + sum(len(p) + 1 for p in parts)
        if full >= path_max or any(len(p) > name_max for p in parts):
            raise ArchiveError(f"cannot extract {label} into {dest}: its entry {info.filename!r} would have a "
                               f"path of {full} bytes, beyond this file system's limit of {path_max - 1} "
                               f"(names {name_max}); set TMPDIR to a shorter path")
    need = sum(i.file_size for i in infos)
    try:
        free = shutil.disk_usage(parent).free
    except OSError:
        return
    if need > free:
        raise ArchiveError(f"cannot extract {label} into {dest}: it needs {_megabytes(need)} and "
                           f"{_megabytes(free)} are free; free some space or set TMPDIR to another disk")


def extract(path, dest, label: str, kind: str = "FMU") -> Path:
    """Extract the ``kind`` archive at ``path`` into the new folder ``dest`` (its missing
    parents are made), within the limits (module docstring); return ``dest``. A failure removes what
    was extracted and raises :class:`ArchiveError`."""
    dest = Path(dest)
    infos = check(path, label, kind)
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ArchiveError(f"cannot extract {label} into {dest}: {exc.strerror or exc}; set TMPDIR to a "
                           f"folder that can take it") from None
    check_destination(dest, infos, label)
    try:
        dest.mkdir()
        with zipfile.ZipFile(path) as z:
            for info in infos:
                target = dest.joinpath(*[p for p in info.filename.split("/") if p])
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with z.open(info) as src, open(target, "wb") as out:
                    shutil.copyfileobj(src, out, 1 << 20)
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError) as exc:
        shutil.rmtree(dest, ignore_errors=True)
        raise ArchiveError(f"{label} is a corrupt {kind} (zip) archive: {exc}") from None
    except OSError as exc:
        shutil.rmtree(dest, ignore_errors=True)
        hint = {errno.ENOSPC: "free some space or set TMPDIR to another disk",
                errno.ENAMETOOLONG: "set TMPDIR to a shorter path",
                getattr(errno, "EDQUOT", errno.ENOSPC): "free some space or set TMPDIR to another disk"}.get(
                    exc.errno, "set TMPDIR to a folder that can take it")
        raise ArchiveError(f"cannot extract {label} into {dest}: {exc.strerror or exc}; {hint}") from None
    return dest
