"""Per-topic stream statistics: counts, rates and gaps (the paper's rate figure, as numbers)."""

from __future__ import annotations

from typing import Any

import numpy as np


def rate_stats(stamps_ns: np.ndarray, gap_factor: float = 3.0, windows: int = 50) -> dict[str, Any]:
    """Rate and gap summary of one stream.

    A gap is an inter-message period longer than `gap_factor` x the median period. `rate_series`
    gives the average rate over consecutive blocks of messages, against the cumulative message
    count at the block's end, like the paper's rate-vs-cumulative-messages plot.
    """
    stamps = np.sort(np.asarray(stamps_ns, dtype=np.int64))
    n = len(stamps)
    out: dict[str, Any] = {"count": int(n)}
    if n == 0:
        return out
    out["first_stamp_s"] = stamps[0] / 1e9
    out["last_stamp_s"] = stamps[-1] / 1e9
    if n < 2:
        return out
    periods = np.diff(stamps) / 1e9
    duration = (stamps[-1] - stamps[0]) / 1e9
    median = float(np.median(periods))
    gap_mask = periods > gap_factor * median if median > 0 else np.zeros(len(periods), bool)
    out.update(
        duration_s=duration,
        rate_hz=(n - 1) / duration if duration > 0 else None,
        median_period_s=median,
        p95_period_s=float(np.percentile(periods, 95)),
        max_gap_s=float(periods.max()),
        gaps=int(gap_mask.sum()),
        gap_time_s=float(periods[gap_mask].sum()),
    )
    block = max(2, n // windows)
    series = []
    for end in range(block, n + 1, block):
        seg = stamps[end - block : end]
        span = (seg[-1] - seg[0]) / 1e9
        series.append([int(end), (block - 1) / span if span > 0 else None])
    out["rate_series"] = series
    return out
