"""Recorded demonstrations from text files (the edge of `screwrail identify`; not the core).

Two layouts, told apart by the first line that is not empty and not a `#` comment:

- **CSV with a header** (the first line has a letter in it). Columns x,y,z are required (TCP
  position [m] in the robot base frame); qx,qy,qz,qw (orientation quaternion x, y, z, w)
  all four or none (none: a position-only demonstration); t (time [s], strictly increasing)
  optional; fx,fy,fz,mx,my,mz optional, all six or none (none -> uniform weights). Other
  columns are ignored, any order.
- **Whitespace-separated numbers, no header** (as tracker logs are written):
  `x y z qx qy qz qw [more columns]` (the extra columns are ignored) or position-only
  `x y z` rows. No time stamps and no wrench.

Without a t column the samples are taken as evenly spaced at `rate` [Hz] (the CLI's `--rate`,
default DEFAULT_RATE); a file with a t column and a stated rate is refused (ambiguous). The
quaternion is accepted within QUATERNION_TOLERANCE of unit length and renormalised (logged
data rounds). Position-only rows get the identity orientation and `has_orientation` False.
Every value must lie in its quantity's range (`COLUMN_LIMITS`, the wire's ranges from
schemas.limits): positions within 100 m, forces within 1e5 N, moments within 1e4 N m, |t|
within 1e10 s. Any problem raises DemonstrationError naming it and the line (the first line
is line 1).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

import se3
from schemas.limits import FORCE, MOMENT, POSITION, STAMP, Limit

Array = NDArray[np.float64]

TIME_COLUMN = "t"
POSITION_COLUMNS = ("x", "y", "z")
QUATERNION_COLUMNS = ("qx", "qy", "qz", "qw")
POSE_COLUMNS = (TIME_COLUMN, *POSITION_COLUMNS, *QUATERNION_COLUMNS)
WRENCH_COLUMNS = ("fx", "fy", "fz", "mx", "my", "mz")
QUATERNION_TOLERANCE = 1e-3  # | |q| - 1 | accepted in a file
MIN_ROWS = 10
DEFAULT_RATE = 30.0  # [Hz] sample rate assumed for files without time stamps (camera rate)
_TIME = Limit("time", "s", -STAMP.high, STAMP.high, "a demonstration's time column")
COLUMN_LIMITS: dict[str, Limit] = {
    "t": _TIME, "x": POSITION, "y": POSITION, "z": POSITION,
    "fx": FORCE, "fy": FORCE, "fz": FORCE, "mx": MOMENT, "my": MOMENT, "mz": MOMENT,
}
"""The range of each column (quaternion components are bounded by the norm check)."""


class DemonstrationError(ValueError):
    """A demonstration file that cannot be used; the message names the problem and line."""


@dataclass(frozen=True)
class Demonstration:
    path: str
    t: Array  # (n,) [s]
    poses: Array  # (n, 4, 4) T_base_tcp (identity rotation when not has_orientation)
    wrenches: Array | None  # (n, 6) (f [N], n [Nm]) or None
    lines: NDArray[np.int64]  # (n,) file line of each sample
    has_orientation: bool = True  # False: position-only rows
    has_time: bool = True  # False: t was made from the rate


def read_demonstration(path: Path, rate: float | None = None) -> Demonstration:
    """Read and validate a demonstration file (CSV with header or whitespace columns)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DemonstrationError(f"cannot read {path}: {exc}") from exc
    return parse_demonstration(text, str(path), rate)


def _number(value: str, column: str, line: int) -> float:
    try:
        x = float(value)
    except ValueError:
        raise DemonstrationError(
            f"line {line}: column '{column}' is not a number: {value.strip()!r}"
        ) from None
    if np.isnan(x):
        raise DemonstrationError(f"line {line}: column '{column}' is NaN")
    if not np.isfinite(x):
        raise DemonstrationError(f"line {line}: column '{column}' is not finite ({value.strip()})")
    limit = COLUMN_LIMITS.get(column)
    if limit is not None and not limit.low <= x <= limit.high:
        raise DemonstrationError(
            f"line {line}: column '{column}' out of range: {x:g} outside "
            f"[{limit.low:g}, {limit.high:g}] {limit.unit}"
        )
    return x


def _check_rate(rate: float | None) -> float:
    r = DEFAULT_RATE if rate is None else float(rate)
    if not (np.isfinite(r) and r > 0):
        raise DemonstrationError(f"rate must be a positive number of Hz, got {rate}")
    return r


def _first_content_line(text: str) -> str | None:
    for raw in text.splitlines():
        s = raw.strip()
        if s and not s.startswith("#"):
            return s
    return None


def parse_demonstration(
    text: str, name: str = "<csv>", rate: float | None = None
) -> Demonstration:
    """Parse a demonstration (see the module docstring for both layouts)."""
    first = _first_content_line(text)
    if first is None:
        raise DemonstrationError(f"{name} is empty: no header line and no data")
    if _all_numbers(first):
        return _parse_columns(text, name, rate)
    return _parse_csv(text, name, rate)


def _all_numbers(line: str) -> bool:
    """True when every comma- or whitespace-separated field of `line` is a float literal."""
    try:
        [float(f) for f in line.replace(",", " ").split()]
    except ValueError:
        return False
    return True


def _check_quaternion(values: list[float], line: int) -> None:
    q_norm = math.hypot(*values)  # no overflow warning on huge components
    if abs(q_norm - 1.0) > QUATERNION_TOLERANCE:
        raise DemonstrationError(
            f"line {line}: quaternion norm {q_norm:.6f} is not within "
            f"{QUATERNION_TOLERANCE:g} of 1"
        )


def _finish(
    name: str,
    t: Array | None,
    positions: Array,
    quaternions: Array | None,
    wrenches: Array | None,
    lines: list[int],
    rate: float | None,
) -> Demonstration:
    n = len(positions)
    if n < MIN_ROWS:
        raise DemonstrationError(f"{name}: only {n} data row(s); need at least {MIN_ROWS}")
    timed = t is not None
    if t is None:
        t = np.arange(n, dtype=np.float64) / _check_rate(rate)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)) if quaternions is None else quaternions
    poses = se3.pose_from_pq(positions, se3.quat_normalize(q))
    return Demonstration(name, t, poses, wrenches, np.array(lines, dtype=np.int64),
                         has_orientation=quaternions is not None, has_time=timed)


def _parse_columns(text: str, name: str, rate: float | None) -> Demonstration:
    """Whitespace-separated `x y z [qx qy qz qw [more]]` rows, no header."""
    rows: list[list[float]] = []
    lines: list[int] = []
    width: int | None = None
    for line, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        fields = s.replace(",", " ").split()
        if width is None:
            if len(fields) not in (3,) and len(fields) < 7:
                raise DemonstrationError(
                    f"line {line}: {len(fields)} columns; expected 3 (x y z) or at least 7 "
                    f"(x y z qx qy qz qw [more]), or a CSV header line"
                )
            width = len(fields)
        elif len(fields) != width:
            raise DemonstrationError(f"line {line}: expected {width} fields, got {len(fields)}")
        use = 3 if width == 3 else 7
        names = (*POSITION_COLUMNS, *QUATERNION_COLUMNS)
        values = [_number(fields[k], names[k], line) for k in range(use)]
        if use == 7:
            _check_quaternion(values[3:7], line)
        rows.append(values)
        lines.append(line)
    if not rows:
        raise DemonstrationError(f"{name}: no data rows")
    data = np.array(rows, dtype=np.float64)
    quats = data[:, 3:7] if data.shape[1] == 7 else None
    return _finish(name, None, data[:, :3], quats, None, lines, rate)


def _parse_csv(text: str, name: str, rate: float | None) -> Demonstration:
    """CSV with a header line (see the module docstring)."""
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise DemonstrationError(f"{name} is empty: no header line") from None
    except csv.Error as exc:
        raise DemonstrationError(f"line 1: unreadable CSV: {exc}") from exc
    missing = [c for c in POSITION_COLUMNS if c not in header]
    quat_present = [c for c in QUATERNION_COLUMNS if c in header]
    if quat_present and len(quat_present) < len(QUATERNION_COLUMNS):
        missing += [c for c in QUATERNION_COLUMNS if c not in header]
    if missing:
        raise DemonstrationError(
            f"line 1: missing column(s) {','.join(missing)} (required: x,y,z, and "
            f"qx,qy,qz,qw all four or none; t and fx,fy,fz,mx,my,mz optional)"
        )
    for c in POSE_COLUMNS + WRENCH_COLUMNS:
        if header.count(c) > 1:
            raise DemonstrationError(f"line 1: column '{c}' appears {header.count(c)} times")
    present = [c for c in WRENCH_COLUMNS if c in header]
    if present and len(present) < len(WRENCH_COLUMNS):
        absent = [c for c in WRENCH_COLUMNS if c not in header]
        raise DemonstrationError(
            f"line 1: wrench columns incomplete: missing {','.join(absent)} "
            f"(give all of {','.join(WRENCH_COLUMNS)} or none)"
        )
    timed = TIME_COLUMN in header
    if timed and rate is not None:
        raise DemonstrationError(
            "line 1: the file has a time column 't'; a rate applies only to files without one"
        )
    columns = (
        ((TIME_COLUMN,) if timed else ())
        + POSITION_COLUMNS
        + (QUATERNION_COLUMNS if quat_present else ())
        + (WRENCH_COLUMNS if present else ())
    )
    where = [header.index(c) for c in columns]
    rows: list[list[float]] = []
    lines: list[int] = []
    off = 1 if timed else 0
    try:
        for row in reader:
            line = reader.line_num
            if not row or all(not f.strip() for f in row):
                continue
            if len(row) != len(header):
                raise DemonstrationError(
                    f"line {line}: expected {len(header)} fields, got {len(row)}"
                )
            values = [_number(row[k], c, line) for k, c in zip(where, columns, strict=True)]
            if quat_present:
                _check_quaternion(values[off + 3 : off + 7], line)
            if timed and rows and values[0] <= rows[-1][0]:
                raise DemonstrationError(
                    f"line {line}: time {values[0]:g} is not after the previous "
                    f"{rows[-1][0]:g} (line {lines[-1]})"
                )
            rows.append(values)
            lines.append(line)
    except csv.Error as exc:
        raise DemonstrationError(f"line {reader.line_num}: unreadable CSV: {exc}") from exc
    if len(rows) < MIN_ROWS:
        raise DemonstrationError(
            f"{name}: only {len(rows)} data row(s); need at least {MIN_ROWS}"
        )
    data = np.array(rows)
    t = data[:, 0] if timed else None
    pos = data[:, off : off + 3]
    quats = data[:, off + 3 : off + 7] if quat_present else None
    k = off + 3 + (4 if quat_present else 0)
    wrenches = data[:, k : k + 6] if present else None
    return _finish(name, t, pos, quats, wrenches, lines, rate)
