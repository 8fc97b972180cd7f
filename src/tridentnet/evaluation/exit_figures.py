"""Figures of the exit metrics (matplotlib, Agg): mode fans at junctions with and without the route, and the
exit-probability reliability curve."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from tridentnet.io import atomic_write_bytes

#: the fan of a junction is drawn for the sample whose vehicle is nearest this far before the node (metres).
FAN_APPROACH_M = 15.0
FAN_HALF_WIDTH_M = 40.0


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


def write_mode_fans(figure: dict, path: str | Path, max_junctions: int = 3) -> Path | None:
    """One row per junction (up to ``max_junctions``), route shown | route hidden: the road graph, the ground
    truth (black, dashed) and every mode coloured and weighted by its probability p(z|m); local metres.

    Returns:
        The PNG's path, or None when there is no junction sample.
    """
    js = figure["samples"]
    if len(js.index) == 0:
        return None
    plt = _pyplot()
    junctions, graph = figure["junctions"], figure["graph"]
    rows = []
    for j in np.unique(js.junction)[:max_junctions]:
        cand = np.flatnonzero(js.junction == j)
        d = np.hypot(*(figure["pose_xy_m"][cand] - junctions[j].xy_m).T)
        rows.append(int(cand[np.argmin(np.abs(d - FAN_APPROACH_M))]))
    fig, axes = plt.subplots(len(rows), 2, figsize=(9, 4.4 * len(rows)), squeeze=False)
    cmap = plt.get_cmap("viridis")
    for r, s in enumerate(rows):
        centre = junctions[js.junction[s]].xy_m
        for c, (key, label) in enumerate((("shown", "route shown"), ("hidden", "route hidden"))):
            ax = axes[r, c]
            for e in range(graph.n_edges):
                p = graph.edge_points_xy_m(e)
                if np.min(np.hypot(*(p - centre).T)) < 2 * FAN_HALF_WIDTH_M:
                    ax.plot(p[:, 0], p[:, 1], color="0.82", lw=9, solid_capstyle="round", zorder=0)
            modes, probs = figure[key][0][s], figure[key][1][s]
            for k in np.argsort(probs):
                ax.plot(modes[k, :, 0], modes[k, :, 1], color=cmap(float(probs[k])), lw=0.8 + 4 * float(probs[k]))
                ax.plot(*modes[k, -1], "o", color=cmap(float(probs[k])), ms=3)
            gt = figure["gt_world_xy"][s]
            ax.plot(gt[:, 0], gt[:, 1], "k--", lw=1.2)
            ax.plot(*figure["pose_xy_m"][s], "ks", ms=6)
            ax.set_xlim(centre[0] - FAN_HALF_WIDTH_M, centre[0] + FAN_HALF_WIDTH_M)
            ax.set_ylim(centre[1] - FAN_HALF_WIDTH_M, centre[1] + FAN_HALF_WIDTH_M)
            ax.set_aspect("equal")
            ax.set_title(f"{label}: max p {probs.max():.2f}, {int((probs >= 0.05).sum())} modes ≥ 0.05", fontsize=9)
            ax.set_xlabel("x east (m)", fontsize=8)
            ax.set_ylabel("y north (m)", fontsize=8)
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, 1))
    fig.colorbar(sm, ax=axes, shrink=0.6, label="p(z | m)")
    out = _save(fig, path)
    plt.close(fig)
    return out


def write_reliability(reliability: list[dict], path: str | Path, ece: float | None = None) -> Path | None:
    """The reliability curve: observed frequency of an exit being taken against its predicted probability (route
    hidden), per bin, with the bins' sample counts; the diagonal is perfect calibration."""
    if not reliability:
        return None
    plt = _pyplot()
    pred = np.array([b["predicted"] for b in reliability])
    obs = np.array([b["observed"] for b in reliability])
    n = np.array([b["n"] for b in reliability])
    fig, ax = plt.subplots(figsize=(4.6, 4.4))
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="perfect")
    ax.plot(pred, obs, "o-", color="tab:blue", label="model (route hidden)")
    for x, y, k in zip(pred, obs, n, strict=True):
        ax.annotate(str(int(k)), (x, y), textcoords="offset points", xytext=(4, -10), fontsize=7)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("predicted exit probability")
    ax.set_ylabel("observed share taking the exit")
    ax.set_title("exit calibration" + (f" (ECE {ece:.3f})" if ece is not None else ""), fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    out = _save(fig, path)
    plt.close(fig)
    return out
