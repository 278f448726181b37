"""TUM trajectory files: `t x y z qx qy qz qw`, t in seconds (9 decimals, exact to the nanosecond)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from graphmap.errors import InputError
from graphmap.geometry import quat_from_yaw, yaw_from_quat
from graphmap.io.atomic import atomic_write_text


def format_stamp(stamp_ns: int) -> str:
    """Nanosecond stamp as exact decimal seconds."""
    sign = "-" if stamp_ns < 0 else ""
    sec, nsec = divmod(abs(int(stamp_ns)), 1_000_000_000)
    return f"{sign}{sec}.{nsec:09d}"


def parse_stamp(text: str) -> int:
    """Decimal seconds as int nanoseconds, without float rounding."""
    text = text.strip()
    sign = -1 if text.startswith("-") else 1
    whole, _, frac = text.lstrip("+-").partition(".")
    if not (whole or frac) or not (whole.isdigit() or whole == "") or not (frac.isdigit() or frac == ""):
        raise ValueError(f"not a decimal timestamp: {text!r}")
    frac = (frac + "000000000")[:9]
    return sign * (int(whole or "0") * 1_000_000_000 + int(frac))


def format_tum(stamps_ns: Iterable[int], poses: np.ndarray) -> str:
    """Planar poses (N, 3) as TUM lines (z = 0, rotation about z only)."""
    lines = []
    for stamp, (x, y, yaw) in zip(stamps_ns, np.asarray(poses, float)):
        qx, qy, qz, qw = quat_from_yaw(yaw)
        lines.append(f"{format_stamp(stamp)} {x:.6f} {y:.6f} 0.000000 {qx:.9f} {qy:.9f} {qz:.9f} {qw:.9f}")
    return "\n".join(lines) + ("\n" if lines else "")


def write_tum(path: Path, stamps_ns: Iterable[int], poses: np.ndarray) -> None:
    """Write planar poses as a TUM file, atomically."""
    atomic_write_text(Path(path), format_tum(stamps_ns, poses))


def read_tum(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file as (stamps_ns int64 (N,), poses (N, 3) x, y, yaw). Errors name the file and line."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    stamps, poses = [], []
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split()
        if len(fields) != 8:
            raise InputError(f"{path}:{lineno}: expected 8 fields 't x y z qx qy qz qw', got {len(fields)}")
        try:
            stamp = parse_stamp(fields[0])
            values = np.array([float(f) for f in fields[1:]])
        except ValueError:
            raise InputError(f"{path}:{lineno}: unparsable number in {line!r}") from None
        if not np.all(np.isfinite(values)):
            raise InputError(f"{path}:{lineno}: NaN or inf in {line!r}")
        stamps.append(stamp)
        poses.append((values[0], values[1], yaw_from_quat(values[3:7])))
    return np.array(stamps, dtype=np.int64), np.array(poses, dtype=float).reshape(-1, 3)
