"""Benchmark plots (matplotlib, headless): trajectory overlay coloured by error, error over time and distance."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from graphmap.evaluation.bench import EstimateResult


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", Path(name.split(":/")[0]).name + name.partition(":/")[2]).strip("_")


def plot_result(result: EstimateResult, out_dir: Path) -> list[Path]:
    """Write the PNGs of one estimate into out_dir; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    slug = _slug(result.name)
    if result.pair is not None and result.ate_trans is not None:
        ref, est, err = result.pair.ref, result.pair.est, result.ate_trans
        fig, ax = plt.subplots(figsize=(7, 6))
        ax.plot(ref.positions[:, 0], ref.positions[:, 1], "k--", lw=1, label="ground truth")
        sc = ax.scatter(est.positions[:, 0], est.positions[:, 1], c=err, s=4, cmap="viridis", label="estimate")
        fig.colorbar(sc, ax=ax, label="ATE [m]")
        ax.set(xlabel="x [m]", ylabel="y [m]", title=f"{result.name}\nATE rmse {np.sqrt(np.mean(err ** 2)):.3f} m")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="best")
        written.append(_save(fig, out_dir / f"{slug}_trajectory.png"))

        t = (ref.stamps_ns - ref.stamps_ns[0]) / (1.0 if ref.indexed else 1e9)
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6))
        a1.plot(t, err, lw=1)
        a1.set(xlabel="frame" if ref.indexed else "time [s]", ylabel="ATE [m]")
        a2.plot(ref.path_distances(), err, lw=1)
        a2.set(xlabel="distance travelled [m]", ylabel="ATE [m]")
        fig.suptitle(result.name)
        written.append(_save(fig, out_dir / f"{slug}_errors.png"))
    if result.relations is not None and result.relations["scored"]:
        rel = result.relations
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6))
        a1.plot(rel["trans"], ".", ms=3)
        a1.set(ylabel="translational [m]", yscale="log")
        a2.plot(rel["rot_deg"], ".", ms=3)
        a2.set(xlabel="relation", ylabel="rotational [deg]", yscale="log")
        fig.suptitle(f"{result.name}: relation errors ({rel['scored']} scored)")
        written.append(_save(fig, out_dir / f"{slug}_relations.png"))
        if result.pair is None:
            fig, ax = plt.subplots(figsize=(7, 6))
            ax.plot(result.series.positions[:, 0], result.series.positions[:, 1], lw=1)
            ax.set(xlabel="x [m]", ylabel="y [m]", title=result.name)
            ax.set_aspect("equal", adjustable="datalim")
            written.append(_save(fig, out_dir / f"{slug}_trajectory.png"))
    return written


def _save(fig, path: Path) -> Path:
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    tmp.replace(path)
    return path
