"""Recorded demonstrations from CSV (the edge of `screwrail identify`; not part of the core).

Header required. Columns t,x,y,z,qx,qy,qz,qw are required (time [s] strictly increasing,
TCP position [m] and orientation quaternion (x, y, z, w) in the robot base frame); the
quaternion is accepted within QUATERNION_TOLERANCE of unit length and renormalised (logged
data rounds). fx,fy,fz,mx,my,mz are optional, all six or none (none -> uniform weights).
Other columns are ignored. Every value must lie in its quantity's range (`COLUMN_LIMITS`:
the wire's, schemas.limits): positions within 100 m, forces within 1e5 N, moments within
1e4 N m, |t| within 1e10 s. Any problem raises DemonstrationError naming it and the line
(the header is line 1).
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

POSE_COLUMNS = ("t", "x", "y", "z", "qx", "qy", "qz", "qw")
WRENCH_COLUMNS = ("fx", "fy", "fz", "mx", "my", "mz")
QUATERNION_TOLERANCE = 1e-3  # | |q| - 1 | accepted in a file
MIN_ROWS = 10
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
    poses: Array  # (n, 4, 4) T_base_tcp
    wrenches: Array | None  # (n, 6) (f [N], n [Nm]) or None
    lines: NDArray[np.int64]  # (n,) file line of each sample


def read_demonstration(path: Path) -> Demonstration:
    """Read and validate a demonstration CSV file."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DemonstrationError(f"cannot read {path}: {exc}") from exc
    return parse_demonstration(text, str(path))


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


def parse_demonstration(text: str, name: str = "<csv>") -> Demonstration:
    """Parse CSV text (see the module docstring for the format)."""
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise DemonstrationError(f"{name} is empty: no header line") from None
    except csv.Error as exc:
        raise DemonstrationError(f"line 1: unreadable CSV: {exc}") from exc
    missing = [c for c in POSE_COLUMNS if c not in header]
    if missing:
        raise DemonstrationError(
            f"line 1: missing column(s) {','.join(missing)} (required: {','.join(POSE_COLUMNS)})"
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
    columns = POSE_COLUMNS + (WRENCH_COLUMNS if present else ())
    where = [header.index(c) for c in columns]
    rows: list[list[float]] = []
    lines: list[int] = []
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
            q_norm = math.hypot(*values[4:8])  # no overflow warning on huge components
            if abs(q_norm - 1.0) > QUATERNION_TOLERANCE:
                raise DemonstrationError(
                    f"line {line}: quaternion norm {q_norm:.6f} is not within "
                    f"{QUATERNION_TOLERANCE:g} of 1"
                )
            if rows and values[0] <= rows[-1][0]:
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
    poses = se3.pose_from_pq(data[:, 1:4], se3.quat_normalize(data[:, 4:8]))
    wrenches = data[:, 8:14] if present else None
    return Demonstration(name, data[:, 0], poses, wrenches, np.array(lines, dtype=np.int64))
