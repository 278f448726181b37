"""`graphmap bench`: score estimated trajectories against ground truth and/or relations."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graphmap.evaluation.metrics import Associated, associate_and_align, ate, error_stats, rpe, segment_drift
from graphmap.evaluation.poses import PoseSeries
from graphmap.evaluation.relations import Relations, relation_errors

DEFAULT_SEGMENTS_M = (1.0, 2.0, 5.0, 10.0, 20.0, 50.0)


@dataclass(frozen=True)
class BenchOptions:
    """How to score: alignment, association tolerance, RPE delta, drift segment lengths."""

    align: str = "se3"
    scale: bool = False
    max_diff_ns: int = 10_000_000
    delta: float = 1.0
    delta_unit: str = "m"
    segments_m: tuple[float, ...] = DEFAULT_SEGMENTS_M
    relation_max_diff_ns: int = 1_000_000


@dataclass
class EstimateResult:
    """Everything measured for one estimate (plus the arrays the plots need)."""

    name: str
    summary: dict[str, Any]
    series: PoseSeries
    pair: Associated | None = None
    ate_trans: np.ndarray | None = None
    relations: dict[str, Any] | None = field(default=None)


def _stats_deg(rad: np.ndarray) -> dict[str, float | int]:
    return error_stats(np.degrees(rad))


def score_estimate(
    est: PoseSeries, gt: PoseSeries | None, relations: Relations | None, opts: BenchOptions
) -> EstimateResult:
    """All metrics that the given references allow, for one estimate."""
    out: dict[str, Any] = {"estimate": est.name, "poses": len(est)}
    result = EstimateResult(est.name, out, est)
    if gt is not None:
        pair = associate_and_align(est, gt, opts.max_diff_ns, opts.align, opts.scale)
        errors = ate(pair)
        out["ate"] = {
            "associated": len(pair.ref),
            "align": opts.align,
            "scale": pair.scale,
            "trans_m": error_stats(errors["trans"]),
            "rot_deg": _stats_deg(errors["rot"]),
        }
        rel = rpe(pair, opts.delta, opts.delta_unit)
        out["rpe"] = {
            "delta": opts.delta,
            "unit": opts.delta_unit,
            "pairs": len(rel["pairs"]),
            "trans_m": error_stats(rel["trans"]),
            "rot_deg": _stats_deg(rel["rot"]),
        }
        drift = segment_drift(pair, list(opts.segments_m))
        if drift:
            per_length = {
                f"{length:g}": {
                    "count": int(len(d["trans_pct"])),
                    "trans_pct": float(d["trans_pct"].mean()),
                    "rot_deg_per_m": float(d["rot_deg_per_m"].mean()),
                }
                for length, d in drift.items()
            }
            out["drift"] = {
                "segments_m": per_length,
                "trans_pct": float(np.mean([d["trans_pct"] for d in per_length.values()])),
                "rot_deg_per_m": float(np.mean([d["rot_deg_per_m"] for d in per_length.values()])),
            }
        else:
            out["drift"] = {"segments_m": {}, "note": "trajectory shorter than the shortest segment length"}
        result.pair, result.ate_trans = pair, errors["trans"]
    if relations is not None:
        scored = relation_errors(est, relations, opts.relation_max_diff_ns)
        out["relations"] = {
            "file": str(relations.path),
            "relations": scored["relations"],
            "scored": scored["scored"],
            "unassociated": scored["unassociated"],
            "max_diff_ms": opts.relation_max_diff_ns / 1e6,
            **scored["stats"],
        }
        result.relations = scored
    return result


def _pm(stats: dict[str, Any], digits: int) -> str:
    if not stats.get("count"):
        return "-"
    return f"{stats['mean']:.{digits}f} ± {stats['std_sample']:.{digits}f}"


def format_table(results: list[EstimateResult]) -> str:
    """One comparison table, a row per estimate, columns for the metrics computed."""
    columns: list[tuple[str, Any]] = [("estimate", lambda s: s["estimate"]), ("poses", lambda s: str(s["poses"]))]
    first = results[0].summary
    if "ate" in first:
        columns += [
            ("ATE rmse m", lambda s: f"{s['ate']['trans_m']['rmse']:.4f}"),
            ("ATE mean m", lambda s: f"{s['ate']['trans_m']['mean']:.4f}"),
            ("ATE max m", lambda s: f"{s['ate']['trans_m']['max']:.4f}"),
            ("RPE m", lambda s: f"{s['rpe']['trans_m']['mean']:.4f}"),
            ("RPE deg", lambda s: f"{s['rpe']['rot_deg']['mean']:.3f}"),
            ("drift %", lambda s: f"{s['drift']['trans_pct']:.2f}" if "trans_pct" in s["drift"] else "-"),
            ("drift deg/m", lambda s: f"{s['drift']['rot_deg_per_m']:.3f}" if "rot_deg_per_m" in s["drift"] else "-"),
        ]
    if "relations" in first:
        columns += [
            ("relations", lambda s: f"{s['relations']['scored']}/{s['relations']['relations']}"),
            ("rel trans m", lambda s: _pm(s["relations"]["trans_m"], 4)),
            ("rel rot deg", lambda s: _pm(s["relations"]["rot_deg"], 3)),
        ]
    rows = [[name for name, _ in columns]] + [[fn(r.summary) for _, fn in columns] for r in results]
    widths = [max(len(row[i]) for row in rows) for i in range(len(columns))]
    lines = ["  ".join(cell.ljust(w) if i == 0 else cell.rjust(w) for i, (cell, w) in enumerate(zip(row, widths)))
             for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    notes = []
    for r in results:
        s = r.summary
        if "ate" in s:
            notes.append(f"{s['estimate']}: {s['ate']['associated']} poses associated with ground truth "
                         f"(align {s['ate']['align']}), RPE over {s['rpe']['pairs']} pairs of "
                         f"{s['rpe']['delta']:g} {s['rpe']['unit']}")
        if "relations" in s:
            rel = s["relations"]
            notes.append(
                f"{s['estimate']}: {rel['scored']} of {rel['relations']} relations scored; {rel['unassociated']} have "
                f"a stamp with no pose within {rel['max_diff_ms']:g} ms; squared errors "
                f"{_pm(rel['trans_sq_m2'], 6)} m², {_pm(rel['rot_sq_deg2'], 3)} deg²"
            )
    return "\n".join(lines + [""] + notes)
