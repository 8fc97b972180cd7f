"""Pictures of closed-loop episodes: an animated GIF per chosen episode and a PNG summary per world.

The GIF is bird's-eye and north-up, centred on the vehicle: the semantic map (the world's palette), the expert's
path (the route, light blue), the trail driven (yellow), every mode of the current plan (cyan, brighter with
probability), the executed plan (green) and the vehicle's footprint (red). Frames are drawn with OpenCV and
written with Pillow.

The summary PNG shows every episode's path over the whole map, one panel per planner; an episode that did not
reach its destination ends in a red cross labelled with its end reason, one that did in a green dot.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from tridentnet.closedloop.vehicle import PACIFICA, VehicleParams, footprint_corners_local_m
from tridentnet.geometry.se2 import Pose2, apply_transform
from tridentnet.io import atomic_write_bytes
from tridentnet.scene.classes import colorize
from tridentnet.scene.crop import crop_ego_centric, crop_pixel_from_local

_ROUTE_BGR = (235, 206, 135)
_TRAIL_BGR = (0, 220, 255)
_PLAN_BGR = (0, 200, 0)
_MODE_BGR = np.array([255.0, 255.0, 0.0])
_CAR_BGR = (0, 0, 255)


def _poly(img: np.ndarray, m: np.ndarray, xy: np.ndarray, color, thickness: int, closed: bool = False) -> None:
    if len(xy) < 2:
        return
    pts = np.rint(apply_transform(m, xy) * 4).astype(np.int32)  # 2 fractional bits
    cv2.polylines(img, [pts.reshape(-1, 1, 2)], closed, color, thickness, cv2.LINE_AA, shift=2)


def episode_frames(
    result,
    semantic_map,
    route_xy_m: np.ndarray,
    every: int = 5,
    max_frames: int = 200,
    size_px: int = 400,
    resolution_m_per_px: float = 0.25,
    params: VehicleParams = PACIFICA,
) -> list[np.ndarray]:
    """RGB frames (size, size, 3) uint8 of an episode (:class:`tridentnet.closedloop.harness.EpisodeResult`).

    Args:
        result: the episode (``modes_xy_m`` / ``mode_probs`` drawn when recorded).
        semantic_map: the world's semantic map.
        route_xy_m: (M, 2) the route drawn underneath (the expert path), local metres.
        every: draw every ``every``-th step (at least; more when ``max_frames`` requires).
        max_frames: at most this many frames.
        size_px: frame size, pixels.
        resolution_m_per_px: metres per pixel.
    """
    n = len(result.t_s)
    stride = max(every, int(np.ceil(n / max_frames)))
    idx = list(range(0, n, stride))
    if idx[-1] != n - 1:
        idx.append(n - 1)
    frames = []
    uv0 = (size_px // 2, size_px // 2)
    for i in idx:
        view = Pose2(float(result.xy_m[i, 0]), float(result.xy_m[i, 1]), np.pi / 2.0)  # north up
        ids = crop_ego_centric(semantic_map, view, (size_px, size_px), resolution_m_per_px)
        img = np.ascontiguousarray(colorize(ids, bgr=True))
        m = crop_pixel_from_local(view, resolution_m_per_px, uv0)
        _poly(img, m, route_xy_m, _ROUTE_BGR, 2)
        _poly(img, m, result.xy_m[: i + 1], _TRAIL_BGR, 2)
        if result.modes_xy_m is not None and i < len(result.modes_xy_m):
            probs = result.mode_probs[i]
            order = np.argsort(probs)
            for k in order:
                w = float(np.clip(probs[k] / max(float(probs.max()), 1e-9), 0.15, 1.0))
                col = tuple(int(c) for c in (_MODE_BGR * w))
                _poly(img, m, np.concatenate([result.xy_m[i : i + 1], result.modes_xy_m[i, k]]), col, 1)
        _poly(img, m, np.concatenate([result.xy_m[i : i + 1], result.plans_xy_m[i]]), _PLAN_BGR, 2)
        corners = footprint_corners_local_m(result.xy_m[i], result.yaw_rad[i], params)
        _poly(img, m, corners, _CAR_BGR, 2, closed=True)
        text = f"{result.planner}  t={result.t_s[i]:5.1f} s  v={result.speed_mps[i]:4.1f} m/s"
        cv2.putText(img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        frames.append(img[:, :, ::-1].copy())
    return frames


def write_gif(path: str | Path, frames: list[np.ndarray], frame_ms: int = 100) -> Path:
    """Write RGB frames as a looping animated GIF (atomically)."""
    import io

    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=frame_ms, loop=0)
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


def summary_png(
    path: str | Path,
    semantic_map,
    results_by_planner: dict[str, list],
    routes_xy_m: list[np.ndarray],
    title: str = "",
    margin_m: float = 40.0,
    max_px: int = 1600,
) -> Path:
    """Every episode's path over the map, one panel per planner (failures marked); written atomically.

    Args:
        path: the PNG to write.
        semantic_map: the world's semantic map.
        results_by_planner: planner name → its EpisodeResults.
        routes_xy_m: the expert paths of the episodes, local metres.
        title: figure title.
        margin_m: map margin around the episodes, metres.
        max_px: the map panel's longer side at most this many pixels.
    """
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = np.concatenate([r for r in routes_xy_m] + [e.xy_m for rs in results_by_planner.values() for e in rs])
    x0, y0 = pts.min(axis=0) - margin_m
    x1, y1 = pts.max(axis=0) + margin_m
    # Sample the map finely (thin roads survive), then average down to the panel's size.
    fine = max(max(x1 - x0, y1 - y0) / (3 * max_px), semantic_map.resolution_m_per_px)
    w, h = int(np.ceil((x1 - x0) / fine)), int(np.ceil((y1 - y0) / fine))
    centre = Pose2(0.5 * (x0 + x1), 0.5 * (y0 + y1), np.pi / 2.0)
    rgb = colorize(crop_ego_centric(semantic_map, centre, (h, w), fine))
    scale = min(1.0, max_px / max(w, h))
    if scale < 1.0:
        rgb = cv2.resize(rgb, (max(int(w * scale), 1), max(int(h * scale), 1)), interpolation=cv2.INTER_AREA)
    names = list(results_by_planner)
    ncols = min(3, len(names))
    nrows = int(np.ceil(len(names) / ncols))
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.5 * ncols, 5.5 * aspect * nrows + 0.6), squeeze=False)
    extent = (x0, x0 + w * fine, y0, y0 + h * fine)
    for ax in axes.ravel()[len(names) :]:
        ax.axis("off")
    for ax, name in zip(axes.ravel(), names, strict=False):
        ax.imshow(rgb, extent=extent, origin="upper", interpolation="nearest")
        for r in routes_xy_m:
            ax.plot(r[:, 0], r[:, 1], color="#87ceeb", lw=2.5, alpha=0.8)
        n_ok = 0
        for e in results_by_planner[name]:
            ax.plot(e.xy_m[:, 0], e.xy_m[:, 1], color="#ffd000", lw=1.2)
            if e.end_reason == "reached":
                n_ok += 1
                ax.plot(*e.xy_m[-1], "o", color="#00c000", ms=5)
            else:
                ax.plot(*e.xy_m[-1], "x", color="red", ms=9, mew=2.5)
                ax.annotate(
                    f"{e.episode_id}: {e.end_reason}",
                    e.xy_m[-1],
                    color="red",
                    fontsize=7,
                    xytext=(4, 4),
                    textcoords="offset points",
                )
        ax.set_title(f"{name}: {n_ok}/{len(results_by_planner[name])} reached", fontsize=10)
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)
