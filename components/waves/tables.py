"""Plain CSV tables of measured data whose header names each column's unit.

The one reader of the measured spectra and elevation records given as CSV
(``components.waves.measured``, ``components.waves.record``): the columns are found by their
units, not by their names, so that a file from any tool reads as long as it says what its
numbers are. A unit is written in brackets or parentheses after the name (``frequency [Hz]``,
``S (m^2/Hz)``, ``time [s]``) or as a suffix of it (``frequency_hz``,
``spectral_density_m2_per_hz``, ``time_s``, ``elevation_m``, the spelling of the package's own
``components/data/buoy_spectra.csv``). Lines starting with ``#`` and blank lines are skipped;
columns without a unit (a label, a case name) are ignored.
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np


class SeaDataError(ValueError):
    """A measured data file that cannot be used as it is (the message names the file, the line
    or the value, and what is wrong)."""


# Canonical unit -> the spellings read as it (after lower-casing and removing blanks, '^',
# '**' and the superscript two).
UNITS: Dict[str, Tuple[str, ...]] = {
    "Hz": ("hz", "1/s", "s-1"),
    "m^2/Hz": ("m2/hz", "m2hz-1", "m2.s", "m2s", "m2_per_hz"),
    "s": ("s", "sec", "seconds"),
    "m": ("m", "metre", "meter", "metres", "meters"),
}
_SUFFIXES = (("_m2_per_hz", "m^2/Hz"), ("_hz", "Hz"), ("_s", "s"), ("_m", "m"))


def _canonical(text: str) -> str:
    return (text.strip().lower().replace(" ", "").replace("²", "2").replace("**", "")
            .replace("^", ""))


def column_unit(name: str) -> str | None:
    """The canonical unit a header cell names (``UNITS``), or None when it names none."""
    m = re.search(r"[\[(]([^\])]*)[\])]\s*$", name)
    if m:
        given = _canonical(m.group(1))
        for unit, spellings in UNITS.items():
            if given in spellings:
                return unit
        return "?" + m.group(1).strip()      # a unit this reader does not know: named in errors
    low = name.strip().lower()
    for suffix, unit in _SUFFIXES:
        if low.endswith(suffix):
            return unit
    return None


@dataclass(frozen=True)
class Table:
    """Numeric columns of a CSV file, chosen by their units."""

    path: Path
    names: Tuple[str, ...]          # the header cells of the chosen columns
    columns: Tuple[np.ndarray, ...]
    lines: np.ndarray               # the file's line number of each row (1-based)


def read(path, units: Sequence[str], what: str, where: str = "") -> Table:
    """The columns of ``path`` whose units are ``units`` (canonical names of ``UNITS``, one
    column each), as float arrays; ``what`` names the data in errors ("spectrum CSV").
    A cell that is not a number raises naming its line; an empty cell reads NaN (the caller
    decides what a missing value means)."""
    path = Path(path)
    what = f"{where} {what}" if where else what
    try:
        text = path.read_text("utf-8-sig")
    except FileNotFoundError:
        raise SeaDataError(f"{what} {str(path)!r} does not exist") from None
    except UnicodeDecodeError as exc:
        raise SeaDataError(f"{what} {path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise SeaDataError(f"{what} {path} cannot be read: {exc.strerror or exc}") from None
    rows: List[Tuple[int, List[str]]] = []
    for number, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        rows.append((number, row))
    if not rows:
        raise SeaDataError(f"{what} {path}: no header line")
    header_line, header = rows[0]
    found = {}
    for i, cell in enumerate(header):
        unit = column_unit(cell)
        if unit in units:
            if unit in found:
                raise SeaDataError(f"{what} {path}: columns {header[found[unit]].strip()!r} and "
                                   f"{cell.strip()!r} both have the unit {unit}; keep one")
            found[unit] = i
    missing = [u for u in units if u not in found]
    if missing:
        named = {cell.strip(): column_unit(cell) for cell in header}
        raise SeaDataError(
            f"{what} {path}: the header (line {header_line}) must name a column in "
            f"{' and one in '.join(missing)}, e.g. "
            f"{','.join(_EXAMPLE.get(u, u) for u in units)}; it names "
            + ", ".join(f"{n!r} ({'unit ' + u.lstrip('?') if u else 'no unit'})"
                        for n, u in named.items()))
    index = [found[u] for u in units]
    values = np.full((len(rows) - 1, len(units)), math.nan)
    lines = np.empty(len(rows) - 1, dtype=int)
    for r, (number, row) in enumerate(rows[1:]):
        lines[r] = number
        for c, i in enumerate(index):
            cell = row[i].strip() if i < len(row) else ""
            if cell == "":
                continue
            try:
                values[r, c] = float(cell)
            except ValueError:
                raise SeaDataError(f"{what} {path}, line {number}: {header[i].strip()!r} is "
                                   f"{cell!r}, not a number") from None
    return Table(path, tuple(header[i].strip() for i in index),
                 tuple(values[:, c].copy() for c in range(len(units))), lines)


class NonFinite(NamedTuple):
    name: str       # the column
    index: int      # of the first non-finite value
    value: float
    count: int      # non-finite values in that column


def first_non_finite(columns: Dict[str, np.ndarray]) -> Optional[NonFinite]:
    """The first non-finite value of the named columns, in their order (None: all finite)."""
    for name, values in columns.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            return NonFinite(name, int(bad[0]), float(values[bad[0]]), int(bad.size))
    return None


_EXAMPLE = {"Hz": "frequency [Hz]", "m^2/Hz": "density [m^2/Hz]", "s": "time [s]",
            "m": "elevation [m]"}


# ---------------------------------------------------------------------------- as text
# A table of numbers carried by one FMI String parameter (the WaveField's measured spectrum
# and record sea): rows separated by ';', values by blanks, each the shortest decimal that
# gives its double back (repr), so the FMU gets the very values the scenario layer computed.
# One String instead of a family of Real parameters: a family of the record's 2048 x 3 Reals
# made the WaveField's model description 2.1 MB, and its parsing and instantiation 2.9 s
# slower for every run, the built-in seas' too (docs/choices.md).
def encode(columns: Sequence[np.ndarray]) -> str:
    """The rows of ``columns`` (equal-length arrays) as 'a b; a b; ...'."""
    return "; ".join(" ".join(repr(float(c[i])) for c in columns) for i in range(len(columns[0])))


def decode(text: str, width: int, name: str, max_rows: int):
    """The columns of a table written by :func:`encode` (None for an empty text); a malformed
    text raises naming ``name``."""
    text = text.strip()
    if not text:
        return None
    rows = [r.split() for r in text.split(";")]
    if len(rows) > max_rows:
        raise ValueError(f"{name}: {len(rows)} rows; at most {max_rows} are supported")
    for i, row in enumerate(rows):
        if len(row) != width:
            raise ValueError(f"{name}: row {i} has {len(row)} values, not {width}: {' '.join(row)!r}")
    try:
        values = np.array(rows, dtype=float)
    except ValueError as exc:
        raise ValueError(f"{name}: not a table of numbers ({exc})") from None
    return tuple(values[:, j].copy() for j in range(width))
