"""The relation metric of Kümmerle et al. 2009, as the Freiburg `metricEvaluator` computes it.

A relation (t1, t2, δ*) is the true pose at t2 in the frame of the pose at t1. With the estimated poses
T1, T2 at those stamps, δ = (x, y, yaw) of inv(T1)·T2; the error is δ - δ* component-wise with the yaw
difference wrapped; translational error hypot(dx, dy) [m], rotational |dyaw| [deg]. Reported as mean and
sample std (n-1) of the absolute and of the squared errors.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graphmap.errors import InputError
from graphmap.evaluation.metrics import error_stats, nearest
from graphmap.evaluation.poses import PoseSeries, planar
from graphmap.geometry import se2_between, wrap_angle
from graphmap.io.tum import parse_stamp


@dataclass
class Relations:
    """Ground-truth relations: stamps (N,), (N,) and relative poses (N, 3) (x, y, yaw)."""

    path: Path
    t1_ns: np.ndarray
    t2_ns: np.ndarray
    deltas: np.ndarray

    def __len__(self) -> int:
        return len(self.t1_ns)


def read_relations(path: Path) -> Relations:
    """Read `t1 t2 x y z roll pitch yaw` lines; errors name the file and line."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    t1, t2, deltas = [], [], []
    for lineno, line in enumerate(text.splitlines(), 1):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        if len(fields) != 8:
            raise InputError(f"{path}:{lineno}: expected 8 fields 't1 t2 x y z roll pitch yaw', got {len(fields)}")
        try:
            a, b = parse_stamp(fields[0]), parse_stamp(fields[1])
            x, y, _z, _roll, _pitch, yaw = (float(f) for f in fields[2:])
        except ValueError:
            raise InputError(f"{path}:{lineno}: unparsable number in {line.strip()!r}") from None
        if not np.all(np.isfinite([x, y, yaw])):
            raise InputError(f"{path}:{lineno}: NaN or inf in {line.strip()!r}")
        t1.append(a)
        t2.append(b)
        deltas.append((x, y, yaw))
    if not t1:
        raise InputError(f"{path}: no relation lines")
    return Relations(path, np.array(t1, np.int64), np.array(t2, np.int64), np.array(deltas, float))


def relation_errors(est: PoseSeries, relations: Relations, max_diff_ns: int = 1_000_000) -> dict:
    """Score every relation whose two stamps both match an estimated pose strictly within max_diff_ns.

    Returns the per-relation errors and their statistics, with how many relations were scored and how
    many could not be associated (never dropped silently).
    """
    order = np.argsort(est.stamps_ns, kind="stable")
    stamps, poses = est.stamps_ns[order], planar(est.poses[order])

    i1 = nearest(stamps, relations.t1_ns, max_diff_ns - 1)
    i2 = nearest(stamps, relations.t2_ns, max_diff_ns - 1)
    ok = (i1 >= 0) & (i2 >= 0)
    delta = se2_between(poses[i1[ok]], poses[i2[ok]])
    diff = delta - relations.deltas[ok]
    diff[:, 2] = wrap_angle(diff[:, 2])
    trans = np.hypot(diff[:, 0], diff[:, 1])
    rot_deg = np.degrees(np.abs(diff[:, 2]))
    return {
        "relations": len(relations),
        "scored": int(ok.sum()),
        "unassociated": int((~ok).sum()),
        "trans": trans,
        "rot_deg": rot_deg,
        "stats": {
            "trans_m": error_stats(trans),
            "rot_deg": error_stats(rot_deg),
            "trans_sq_m2": error_stats(trans**2),
            "rot_sq_deg2": error_stats(rot_deg**2),
        },
    }
