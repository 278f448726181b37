"""The interface every data source implements, plus `open_source` and `require_topics`."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

from graphmap.config import Topics
from graphmap.errors import InputError
from graphmap.records import Record

CARMEN_SUFFIXES = (".clf", ".log", ".txt")
BAG_SUFFIXES = (".bag", ".mcap", ".db3")
MAX_EXAMPLES = 5


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a source: type, message count, first/last stamp and a short description."""

    topic: str
    msgtype: str
    count: int
    first_ns: int | None
    last_ns: int | None
    detail: str = ""


class SkipCounter:
    """Counts skipped messages per topic and reason, keeping a few examples (e.g. line numbers)."""

    def __init__(self) -> None:
        self._counts: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
        self._examples: dict[tuple[str, str], list[str]] = defaultdict(list)

    def add(self, topic: str, reason: str, n: int = 1, example: str | None = None) -> None:
        """Count `n` skips of `reason` on `topic`; `example` (e.g. "line 12") is kept for the first few."""
        self._counts[topic][reason] += n
        if example is not None and len(ex := self._examples[(topic, reason)]) < MAX_EXAMPLES:
            ex.append(example)

    def as_dict(self) -> dict[str, dict[str, int]]:
        """{topic: {reason: count}}."""
        return {t: dict(r) for t, r in self._counts.items()}

    def examples(self, topic: str, reason: str) -> list[str]:
        """The first few examples recorded for one topic and reason."""
        return list(self._examples.get((topic, reason), []))

    def total(self, topic: str | None = None) -> int:
        """All skips, or those of one topic."""
        if topic is not None:
            return sum(self._counts.get(topic, {}).values())
        return sum(sum(r.values()) for r in self._counts.values())


@runtime_checkable
class Source(Protocol):
    """A recorded data source (bag or log)."""

    path: Path
    skips: SkipCounter

    def summary(self) -> list[TopicSummary]:
        """Every topic with its count and stamps; cheap (index/metadata, at most one message per topic)."""
        ...

    def records(self) -> Iterator[Record]:
        """All supported records in nondecreasing stamp order; bad messages are counted in `skips`."""
        ...


def scan_detail(n: int, angle_min: float, angle_increment: float, time_increment: float = 0.0) -> str:
    """e.g. "180 beams, 1.000 deg, -90.0..89.0 deg" (first..last beam), and ", swept in 99.7 ms" for a
    LiDAR that measures its beams in turn (de-skewed: `slam.deskew`)."""
    deg = 180.0 / math.pi
    last = angle_min + angle_increment * max(n - 1, 0)
    sweep = f", swept in {abs(time_increment) * max(n - 1, 0) * 1e3:.1f} ms" if time_increment else ""
    return f"{n} beams, {angle_increment * deg:.3f} deg, {angle_min * deg:.1f}..{last * deg:.1f} deg{sweep}"


def _kind(path: Path) -> str | None:
    name = path.name.lower()
    if name.endswith(".gz"):
        return "carmen" if name[:-3].endswith(CARMEN_SUFFIXES) else None
    if name.endswith(CARMEN_SUFFIXES):
        return "carmen"
    if path.is_dir() or name.endswith(BAG_SUFFIXES):
        return "bag"
    return None


def open_source(path: Path, topics: Topics, reorder_window_s: float = 0.5,
                max_reorder_window_s: float = 5.0) -> Source:
    """Open a CARMEN log (.clf/.log/.txt, optionally .gz) or a bag (ROS 1 .bag, ROS 2 dir, .mcap, .db3)."""
    path = Path(path)
    kind = _kind(path)
    if kind is None:
        raise InputError(
            f"{path}: unsupported input; expected a ROS 1 .bag, a ROS 2 bag directory, a .mcap or .db3 file, "
            "or a CARMEN log (.clf, .log, .txt, optionally .gz)"
        )
    if not path.exists():
        raise InputError(f"{path}: no such file or directory")
    if kind == "carmen":
        from graphmap.io.carmen import CarmenSource

        return CarmenSource(path, topics)
    from graphmap.io.bag import BagSource

    return BagSource(path, topics, reorder_window_s, max_reorder_window_s)


def require_topics(source: Source, topics: list[str], summary: list[TopicSummary] | None = None) -> None:
    """InputError naming the file, the first absent topic (with its expected type) and the topics present
    (`summary`: the source's, if already read)."""
    present = {s.topic: s for s in (source.summary() if summary is None else summary) if s.count > 0}
    expected = _expected_types(source)
    for topic in topics:
        if topic not in present:
            kind = f" ({expected[topic]})" if topic in expected else ""
            have = ", ".join(f"{t} ({s.msgtype})" for t, s in sorted(present.items())) or "none"
            raise InputError(f"{source.path}: required topic {topic}{kind} is absent; topics present: {have}")


def _expected_types(source: Source) -> dict[str, str]:
    topics = getattr(source, "topics", None)
    if topics is None:
        return {}
    from graphmap.io.bag import contract_types

    return {t: m for t, (m, _) in contract_types(topics).items()}
