"""A small tf buffer: static and time-stamped dynamic edges of a frame tree, interpolated lookups.

`lookup(target, source, t)` returns the 4x4 pose of `source` in `target` (it maps points in `source`
coordinates to `target`), composed through the common ancestor of the two frames. Dynamic edges are
interpolated between the bracketing samples (linear translation, slerp rotation); an exact stamp returns
the sample. Outside an edge's buffered span a lookup within `max_extrapolation_ns` uses the nearest
sample (no extrapolation), beyond it raises `TfLookupError`. Static edges hold at any time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from graphmap.geometry import quat_from_rpy, se3
from graphmap.records import Transform

NS = 1e9


class TfLookupError(LookupError):
    """A transform is not available: unknown or unconnected frames, or a stamp outside the buffer."""


def slerp(q0: np.ndarray, q1: np.ndarray, alpha: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions (x, y, z, w) along the shorter arc."""
    q0 = np.asarray(q0, float) / np.linalg.norm(q0)
    q1 = np.asarray(q1, float) / np.linalg.norm(q1)
    dot = float(q0 @ q1)
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly parallel: normalised lerp is exact to rounding
        q = q0 + alpha * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    s = np.sin(theta)
    return (np.sin((1.0 - alpha) * theta) / s) * q0 + (np.sin(alpha * theta) / s) * q1


def interpolate(
    stamps: np.ndarray, xyz: np.ndarray, quats: np.ndarray, t: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """(translation, quaternion) at `t` from sorted samples; None when `t` is outside [first, last]."""
    if t < stamps[0] or t > stamps[-1]:
        return None
    i = int(np.searchsorted(stamps, t, side="left"))
    if stamps[i] == t:
        return xyz[i].copy(), quats[i].copy()
    t0, t1 = int(stamps[i - 1]), int(stamps[i])
    alpha = (t - t0) / (t1 - t0)
    return xyz[i - 1] + alpha * (xyz[i] - xyz[i - 1]), slerp(quats[i - 1], quats[i], alpha)


@dataclass
class _Series:
    """Time-sorted samples of one dynamic edge in growable arrays; live samples are [lo, hi)."""

    parent: str
    t: np.ndarray = field(default_factory=lambda: np.empty(16, np.int64))
    xyz: np.ndarray = field(default_factory=lambda: np.empty((16, 3)))
    q: np.ndarray = field(default_factory=lambda: np.empty((16, 4)))
    lo: int = 0
    hi: int = 0

    def view(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.t[self.lo : self.hi], self.xyz[self.lo : self.hi], self.q[self.lo : self.hi]

    def _room(self) -> None:
        if self.hi < len(self.t):
            return
        n = self.hi - self.lo
        cap = len(self.t) if n <= len(self.t) // 2 else 2 * len(self.t)
        for name in ("t", "xyz", "q"):
            old = getattr(self, name)
            new = np.empty((cap, *old.shape[1:]), old.dtype)
            new[:n] = old[self.lo : self.hi]
            setattr(self, name, new)
        self.lo, self.hi = 0, n

    def add(self, t: int, xyz: np.ndarray, q: np.ndarray) -> None:
        stamps = self.t[self.lo : self.hi]
        i = self.lo + int(np.searchsorted(stamps, t, side="left"))
        if i < self.hi and self.t[i] == t:  # same stamp: replace
            self.xyz[i], self.q[i] = xyz, q
            return
        self._room()
        i = self.lo + int(np.searchsorted(self.t[self.lo : self.hi], t, side="left"))
        if i < self.hi:  # late sample: shift the newer ones up by one
            for arr in (self.t, self.xyz, self.q):
                arr[i + 1 : self.hi + 1] = arr[i : self.hi].copy()
        self.t[i], self.xyz[i], self.q[i] = t, xyz, q
        self.hi += 1

    def prune(self, oldest: int) -> None:
        """Drop samples before `oldest`, keeping the one just before it (to interpolate at `oldest`)."""
        k = int(np.searchsorted(self.t[self.lo : self.hi], oldest, side="left"))
        self.lo += max(0, min(k - 1, self.hi - self.lo - 1))


class TfBuffer:
    """Static + dynamic transform tree with interpolated lookups (see module docstring).

    `cache_duration_ns`: dynamic samples older than the newest sample of their edge by more than this are
    dropped (None keeps everything, for offline runs).
    """

    def __init__(
        self, cache_duration_ns: int | None = 10_000_000_000, max_extrapolation_ns: int = 50_000_000
    ) -> None:
        self.cache_duration_ns = cache_duration_ns
        self.max_extrapolation_ns = int(max_extrapolation_ns)
        self._static: dict[str, tuple[str, np.ndarray]] = {}  # child -> (parent, 4x4)
        self._dynamic: dict[str, _Series] = {}  # child -> samples

    def add(self, transform: Transform) -> None:
        """Add one transform (pose of `child` in `parent`); static ones hold at any time.

        A frame has one parent: a transform naming a new parent for a child replaces the old edge.
        """
        child, parent = transform.child, transform.parent
        if transform.static:
            self._dynamic.pop(child, None)
            self._static[child] = (parent, se3(transform.translation, transform.rotation))
            return
        self._static.pop(child, None)
        series = self._dynamic.get(child)
        if series is None or series.parent != parent:
            series = self._dynamic[child] = _Series(parent)
        q = np.asarray(transform.rotation, float)
        series.add(int(transform.stamp_ns), np.asarray(transform.translation, float), q / np.linalg.norm(q))
        if self.cache_duration_ns is not None:
            newest = int(series.t[series.hi - 1])
            if int(series.t[series.lo]) < newest - 2 * self.cache_duration_ns:  # amortised pruning
                series.prune(newest - self.cache_duration_ns)

    def add_static(self, parent: str, child: str, xyz: list[float], rpy: list[float]) -> None:
        """Static pose of `child` in `parent` from a translation and roll/pitch/yaw (config extrinsics)."""
        self._static[child] = (parent, se3(np.asarray(xyz, float), quat_from_rpy(*rpy)))
        self._dynamic.pop(child, None)

    def frames(self) -> set[str]:
        """Every frame the buffer knows."""
        out = set(self._static) | set(self._dynamic)
        out |= {p for p, _ in self._static.values()} | {s.parent for s in self._dynamic.values()}
        return out

    def has_edge(self, child: str) -> bool:
        """True when `child` has a parent (static or dynamic)."""
        return child in self._static or child in self._dynamic

    def _parent(self, frame: str) -> str | None:
        if frame in self._static:
            return self._static[frame][0]
        if frame in self._dynamic:
            return self._dynamic[frame].parent
        return None

    def _chain(self, frame: str) -> list[str]:
        chain = [frame]
        while (p := self._parent(chain[-1])) is not None:
            if p in chain:
                raise TfLookupError(f"tf loop through frame {p!r}")
            chain.append(p)
        return chain

    def _edge(self, child: str, stamp_ns: int, target: str, source: str) -> np.ndarray:
        """Pose of `child` in its parent at `stamp_ns`."""
        if child in self._static:
            return self._static[child][1]
        s = self._dynamic[child]
        t, xyz, q = s.view()
        got = interpolate(t, xyz, q, stamp_ns)
        if got is None:
            nearest = 0 if stamp_ns < t[0] else len(t) - 1
            if abs(stamp_ns - int(t[nearest])) > self.max_extrapolation_ns:
                raise TfLookupError(
                    f"cannot look up {source!r} in {target!r} at {stamp_ns / NS:.9f} s: edge {s.parent!r} -> "
                    f"{child!r} has data for {t[0] / NS:.9f}..{t[-1] / NS:.9f} s only "
                    f"(max extrapolation {self.max_extrapolation_ns / NS:.3f} s)"
                )
            got = xyz[nearest].copy(), q[nearest].copy()
        return se3(*got)

    def lookup(self, target_frame: str, source_frame: str, stamp_ns: int) -> np.ndarray:
        """4x4 pose of `source_frame` in `target_frame` at `stamp_ns` (maps source points to target)."""
        known = self.frames()
        for f in (target_frame, source_frame):
            if f not in known:
                raise TfLookupError(
                    f"cannot look up {source_frame!r} in {target_frame!r}: unknown frame {f!r}"
                )
        up_s, up_t = self._chain(source_frame), self._chain(target_frame)
        common = next((f for f in up_s if f in set(up_t)), None)
        if common is None:
            raise TfLookupError(
                f"cannot look up {source_frame!r} in {target_frame!r}: the frames are not connected "
                f"(roots {up_s[-1]!r} and {up_t[-1]!r})"
            )
        stamp_ns = int(stamp_ns)

        def to_common(chain: list[str]) -> np.ndarray:
            m = np.eye(4)
            for child in chain[: chain.index(common)]:  # child -> parent, up to the common ancestor
                m = self._edge(child, stamp_ns, target_frame, source_frame) @ m
            return m

        return np.linalg.inv(to_common(up_t)) @ to_common(up_s)
