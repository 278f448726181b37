"""2D g2o pose graphs: read, write (exact round trip) and convert to/from GTSAM.

Format (one record a line, `#` starts a comment):
- `VERTEX_SE2 id x y theta`: initial guess of pose `id`.
- `EDGE_SE2 i j dx dy dtheta I11 I12 I13 I22 I23 I33`: relative pose Z_ij with its information matrix
  (upper triangle, order x, y, theta); error e = Log(Z^-1 Xi^-1 Xj), cost 1/2 sum e^T I e.
- `FIX id`: vertex held fixed (kept in `PoseGraphData.fixed`).
Other tags are counted in `PoseGraphData.ignored`, not errors. Malformed lines raise `InputError`
naming `file:line`.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from graphmap.errors import InputError
from graphmap.io.atomic import atomic_write_text

Pose = tuple[float, float, float]
_UPPER = np.triu_indices(3)
# Prior anchoring the first vertex (the README's cost convention). At an optimum it costs ~0: the
# gauge is free, so the rest of the graph aligns to it.
PRIOR_SIGMAS = (1e-3, 1e-3, 1e-4)


@dataclass(frozen=True)
class Edge:
    """Relative-pose measurement from vertex `i` to vertex `j`."""

    i: int
    j: int
    measurement: np.ndarray  # (3,) dx, dy, dtheta
    information: np.ndarray  # (3, 3) symmetric, order x, y, theta


@dataclass
class PoseGraphData:
    """A 2D pose graph: initial guesses (possibly none), edges, fixed vertices, ignored tag counts."""

    vertices: dict[int, Pose] = field(default_factory=dict)
    edges: list[Edge] = field(default_factory=list)
    fixed: list[int] = field(default_factory=list)
    ignored: dict[str, int] = field(default_factory=dict)

    def node_ids(self) -> list[int]:
        """Sorted ids of all vertices and edge endpoints."""
        ids = set(self.vertices)
        for e in self.edges:
            ids.add(e.i)
            ids.add(e.j)
        return sorted(ids)

    def anchor(self) -> int:
        """The vertex the prior holds: the first FIX vertex, else the lowest id."""
        ids = self.node_ids()
        return self.fixed[0] if self.fixed and self.fixed[0] in ids else ids[0]

    def edge_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(i (m,), j (m,), measurement (m, 3), information (m, 3, 3)) of all edges."""
        m = len(self.edges)
        i = np.fromiter((e.i for e in self.edges), dtype=np.int64, count=m)
        j = np.fromiter((e.j for e in self.edges), dtype=np.int64, count=m)
        z = np.array([e.measurement for e in self.edges], dtype=float).reshape(m, 3)
        info = np.array([e.information for e in self.edges], dtype=float).reshape(m, 3, 3)
        return i, j, z, info

    def with_poses(self, poses: dict[int, Pose]) -> PoseGraphData:
        """Copy with `poses` as the vertices (e.g. an optimised estimate to write out)."""
        return PoseGraphData(dict(poses), list(self.edges), list(self.fixed), dict(self.ignored))


def _numbers(fields: list[str], tag: str, where: str) -> list[float]:
    try:
        values = [float(p) for p in fields]
    except ValueError:
        raise InputError(f"{where}: malformed {tag} line: not a number in {' '.join(fields)!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"{where}: malformed {tag} line: non-finite number")
    return values


def _node_id(text: str, tag: str, where: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise InputError(f"{where}: malformed {tag} line: vertex id {text!r} is not an integer") from None
    if value < 0:
        raise InputError(f"{where}: malformed {tag} line: negative vertex id {value}")
    return value


def parse_g2o(text: str, name: str = "<g2o>") -> PoseGraphData:
    """Parse g2o text; errors name `name:line`."""
    data = PoseGraphData()
    ignored: Counter[str] = Counter()
    vertex_line: dict[int, int] = {}
    edge_lines: list[int] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        tag, where = parts[0], f"{name}:{lineno}"
        if tag == "VERTEX_SE2":
            if len(parts) != 5:
                raise InputError(
                    f"{where}: malformed VERTEX_SE2 line: expected id x y theta, got {len(parts) - 1} fields"
                )
            vid = _node_id(parts[1], tag, where)
            x, y, th = _numbers(parts[2:], tag, where)
            if vid in data.vertices:
                raise InputError(f"{where}: duplicate VERTEX_SE2 {vid} (first on line {vertex_line[vid]})")
            data.vertices[vid] = (x, y, th)
            vertex_line[vid] = lineno
        elif tag == "EDGE_SE2":
            if len(parts) != 12:
                raise InputError(
                    f"{where}: malformed EDGE_SE2 line: expected i j dx dy dtheta + 6 information entries, "
                    f"got {len(parts) - 1} fields"
                )
            i, j = _node_id(parts[1], tag, where), _node_id(parts[2], tag, where)
            if i == j:
                raise InputError(f"{where}: malformed EDGE_SE2 line: edge from vertex {i} to itself")
            values = _numbers(parts[3:], tag, where)
            info = np.zeros((3, 3))
            info[_UPPER] = values[3:]
            info = info + np.triu(info, 1).T
            if np.linalg.eigvalsh(info)[0] <= 0.0:
                raise InputError(
                    f"{where}: malformed EDGE_SE2 line: information matrix is not positive definite"
                )
            data.edges.append(Edge(i, j, np.array(values[:3]), info))
            edge_lines.append(lineno)
        elif tag == "FIX":
            if len(parts) < 2:
                raise InputError(f"{where}: malformed FIX line: no vertex id")
            data.fixed.extend(_node_id(p, tag, where) for p in parts[1:])
        else:
            ignored[tag] += 1
    data.ignored = dict(ignored)
    if data.vertices:
        for e, lineno in zip(data.edges, edge_lines):
            for v in (e.i, e.j):
                if v not in data.vertices:
                    raise InputError(
                        f"{name}:{lineno}: EDGE_SE2 {e.i} {e.j} refers to vertex {v}, which has no VERTEX_SE2"
                    )
    return data


def read_g2o(path: Path | str) -> PoseGraphData:
    """Read a 2D g2o file (`InputError` if missing, unreadable or malformed)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    return parse_g2o(text, str(path))


def _fmt(v: float) -> str:
    return repr(float(v))  # shortest text that parses back to the same double


def format_g2o(data: PoseGraphData) -> str:
    """g2o text of `data`; `parse_g2o` of it gives back exactly the same numbers."""
    lines = [f"VERTEX_SE2 {k} {' '.join(map(_fmt, p))}" for k, p in sorted(data.vertices.items())]
    for e in data.edges:
        nums = [*e.measurement, *np.asarray(e.information)[_UPPER]]
        lines.append(f"EDGE_SE2 {e.i} {e.j} {' '.join(map(_fmt, nums))}")
    lines += [f"FIX {v}" for v in data.fixed]
    return "\n".join(lines) + "\n"


def write_g2o(path: Path | str, data: PoseGraphData) -> None:
    """Write `data` atomically as a g2o file."""
    atomic_write_text(Path(path), format_g2o(data))


def _compose(a: np.ndarray, z: np.ndarray) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    th = a[2] + z[2]
    th = math.atan2(math.sin(th), math.cos(th))
    return np.array([a[0] + c * z[0] - s * z[1], a[1] + s * z[0] + c * z[1], th])


def _inverse(z: np.ndarray) -> np.ndarray:
    c, s = math.cos(z[2]), math.sin(z[2])
    return np.array([-c * z[0] - s * z[1], s * z[0] - c * z[1], -z[2]])


def odometry_guess(data: PoseGraphData) -> dict[int, Pose]:
    """Poses composed along the odometry chain i -> i+1 from the first vertex (at the origin).

    Vertices the chain does not reach are placed through a breadth-first spanning tree of the other edges.
    """
    ids = data.node_ids()
    if not ids:
        return {}
    poses: dict[int, np.ndarray] = {ids[0]: np.zeros(3)}
    chain = {(e.i, e.j): e.measurement for e in data.edges if e.j == e.i + 1}
    for k in ids[1:]:
        z = chain.get((k - 1, k))
        if z is not None and k - 1 in poses:
            poses[k] = _compose(poses[k - 1], z)
    if len(poses) < len(ids):
        adjacency: dict[int, list[tuple[int, np.ndarray]]] = {}
        for e in data.edges:
            adjacency.setdefault(e.i, []).append((e.j, e.measurement))
            adjacency.setdefault(e.j, []).append((e.i, _inverse(e.measurement)))
        frontier = list(poses)
        while frontier:
            nxt = []
            for a in frontier:
                for b, z in adjacency.get(a, []):
                    if b not in poses:
                        poses[b] = _compose(poses[a], z)
                        nxt.append(b)
            frontier = nxt
        for k in ids:  # disconnected pieces: each from the origin
            if k not in poses:
                poses[k] = np.zeros(3)
    return {k: (float(p[0]), float(p[1]), float(p[2])) for k, p in sorted(poses.items())}


def initial_poses(data: PoseGraphData) -> dict[int, Pose]:
    """The file's guesses if it has vertices, else the odometry chain."""
    return dict(data.vertices) if data.vertices else odometry_guess(data)


def poses_to_values(poses: dict[int, Pose]):
    """gtsam.Values of Pose2 keyed by vertex id."""
    import gtsam

    values = gtsam.Values()
    for k, (x, y, th) in poses.items():
        values.insert(k, gtsam.Pose2(x, y, th))
    return values


def values_to_poses(values) -> dict[int, Pose]:
    """{id: (x, y, theta)} of every Pose2 in a gtsam.Values."""
    out = {}
    for k in sorted(values.keys()):
        p = values.atPose2(k)
        out[int(k)] = (p.x(), p.y(), p.theta())
    return out


def to_gtsam(data: PoseGraphData, poses: dict[int, Pose] | None = None):
    """(NonlinearFactorGraph, Values): BetweenFactorPose2 with the full information matrix per edge,
    plus a prior on the first vertex (lowest id, or the first FIX vertex) at its initial pose.

    Initial values: `poses` if given, else the file's vertices, else the odometry chain.
    """
    import gtsam

    poses = initial_poses(data) if poses is None else poses
    graph = gtsam.NonlinearFactorGraph()
    for e in data.edges:
        noise = gtsam.noiseModel.Gaussian.Information(np.asarray(e.information, dtype=float))
        graph.add(gtsam.BetweenFactorPose2(e.i, e.j, gtsam.Pose2(*map(float, e.measurement)), noise))
    values = poses_to_values(poses)
    if poses:
        anchor = data.anchor()
        prior = gtsam.noiseModel.Diagonal.Sigmas(np.array(PRIOR_SIGMAS))
        graph.add(gtsam.PriorFactorPose2(anchor, gtsam.Pose2(*poses[anchor]), prior))
    return graph, values


def noise_information(noise) -> np.ndarray:
    """3x3 information matrix of a Gaussian noise model (of the Gaussian inside a Robust one)."""
    import gtsam

    if isinstance(noise, gtsam.noiseModel.Robust):
        noise = noise.noise()
    return np.array(noise.information(), dtype=float)


def from_gtsam(graph, values=None) -> PoseGraphData:
    """PoseGraphData of the BetweenFactorPose2 factors of `graph` (other factors skipped) and `values`.

    The first PriorFactorPose2's key, if any, becomes `fixed[0]` (the anchor)."""
    import gtsam

    data = PoseGraphData()
    for idx in range(graph.size()):
        f = graph.at(idx)
        if isinstance(f, gtsam.PriorFactorPose2) and not data.fixed:
            data.fixed.append(int(f.keys()[0]))
        if not isinstance(f, gtsam.BetweenFactorPose2):
            continue
        z = f.measured()
        i, j = f.keys()
        data.edges.append(Edge(int(i), int(j), np.array([z.x(), z.y(), z.theta()]),
                               noise_information(f.noiseModel())))
    if values is not None:
        data.vertices = values_to_poses(values)
    return data
