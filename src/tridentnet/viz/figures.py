"""Figures: the paper's Figure 6 panels (OpenCV, exact pixels) and plots (matplotlib, Agg).

Scene panel (one per sample, S × S px = the semantic crop at the dataset's resolution, heading up, the rear
axle at the ego pixel; all geometry from :class:`~tridentnet.input_spec.InputSpec`): the crop in the palette of
:func:`tridentnet.scene.classes.colorize`; all K modes in yellow with opacity 0.15 + 0.85 · p_k / max p (the least
likely drawn first); the most likely mode green; the ground truth blue; a red 10 × 10 px box centred on the rear
axle. Plan panel beside it: the global plan (black background, white roads, green route) scaled (nearest) to the
same height, the ego as the same red box at its ego pixel.
All colours here are RGB; :func:`write_png` converts to OpenCV's BGR.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType

import cv2
import numpy as np

from tridentnet.batch import BEST_XY_M, MODE_PROBS, MODES_XY_M
from tridentnet.geometry.se2 import apply_transform, pixel_from_ego_matrix
from tridentnet.input_spec import InputSpec
from tridentnet.io import atomic_write_bytes
from tridentnet.scene.classes import colorize

GT_RGB = (0, 0, 255)
BEST_RGB = (0, 255, 0)
MODE_RGB = (255, 215, 0)
EGO_RGB = (255, 0, 0)
PLAN_LUT_RGB = np.array([[0, 0, 0], [255, 255, 255], [0, 255, 0]] + [[128, 128, 128]] * 253, dtype=np.uint8)
EGO_BOX_PX = 10
CAPTION_PX = 22
#: Loss-curve subplots, in this order first; throughput and learning rate are left out.
CURVE_ORDER: tuple[str, ...] = (
    "loss",
    "nll",
    "kl",
    "mse",
    "mi",
    "ade_full_m",
    "ade_half_m",
    "fde_m",
    "mde_m",
    "min_ade_k_m",
    "min_fde_k_m",
    "modes_used",
)
SKIPPED_CURVES: frozenset[str] = frozenset({"samples_per_s", "lr"})


def pixels_from_ego(xy_ego_m: np.ndarray, resolution_m_per_px: float, ego_pixel_uv: tuple[float, float]) -> np.ndarray:
    """Ego points (..., 2) metres → pixel (u, v) (..., 2) int32 of a heading-up image (nearest pixel)."""
    uv = apply_transform(pixel_from_ego_matrix(resolution_m_per_px, ego_pixel_uv), xy_ego_m)
    return np.rint(uv).astype(np.int32)


def _draw_trajectory(
    img: np.ndarray,
    uv: np.ndarray,
    rgb: tuple[int, int, int],
    radius: int,
    thickness: int,
    origin_uv: tuple[int, int],
) -> None:
    pts = np.vstack([np.asarray(origin_uv, dtype=np.int32)[None], uv]).reshape(-1, 1, 2)
    cv2.polylines(img, [pts], isClosed=False, color=rgb, thickness=thickness, lineType=cv2.LINE_8)
    for u, v in uv:
        cv2.circle(img, (int(u), int(v)), radius, rgb, thickness=-1, lineType=cv2.LINE_8)


def draw_ego_box(img: np.ndarray, ego_pixel_uv: tuple[int, int], size_px: int = EGO_BOX_PX) -> None:
    """A filled red ``size_px`` square centred on the ego pixel (the lab's marker), in place."""
    u, v = int(ego_pixel_uv[0]), int(ego_pixel_uv[1])
    h = size_px // 2
    cv2.rectangle(img, (u - h, v - h), (u - h + size_px - 1, v - h + size_px - 1), EGO_RGB, thickness=-1)


def scene_panel(
    semantic: np.ndarray,
    gt_xy: np.ndarray | None,
    best_xy: np.ndarray | None,
    modes_xy: np.ndarray | None,
    mode_probs: np.ndarray | None,
    input_spec: InputSpec,
) -> np.ndarray:
    """The Figure 6 scene of one sample.

    Args:
        semantic: (S, S) uint8 class ids, heading-up, ego at ``input_spec.semantic_ego_pixel_uv``.
        gt_xy: (H, 2) ground truth, ego metres (None: not drawn).
        best_xy: (H, 2) the most likely mode, ego metres (None: not drawn).
        modes_xy: (K, H, 2) all modes, ego metres (None: not drawn).
        mode_probs: (K,) their probabilities (None: all drawn alike).
        input_spec: the crop's geometry (resolution and ego pixel).

    Returns:
        (S, S, 3) uint8 RGB.
    """
    sem = np.asarray(semantic)
    ego = input_spec.semantic_ego_pixel_uv
    resolution_m_per_px = input_spec.semantic_resolution_m_per_px
    img = np.ascontiguousarray(colorize(sem))
    if modes_xy is not None:
        probs = np.ones(len(modes_xy)) if mode_probs is None else np.asarray(mode_probs, dtype=np.float64)
        p_max = max(float(probs.max()), 1e-12)
        for k in np.argsort(probs):
            overlay = img.copy()
            _draw_trajectory(overlay, pixels_from_ego(modes_xy[k], resolution_m_per_px, ego), MODE_RGB, 2, 1, ego)
            alpha = 0.15 + 0.85 * float(probs[k]) / p_max
            img = cv2.addWeighted(overlay, alpha, img, 1.0 - alpha, 0.0)
    if best_xy is not None:
        _draw_trajectory(img, pixels_from_ego(best_xy, resolution_m_per_px, ego), BEST_RGB, 3, 2, ego)
    if gt_xy is not None:
        _draw_trajectory(img, pixels_from_ego(gt_xy, resolution_m_per_px, ego), GT_RGB, 3, 2, ego)
    draw_ego_box(img, ego)
    return img


def plan_panel(plan_codes: np.ndarray, height_px: int, ego_pixel_uv: tuple[int, int]) -> np.ndarray:
    """The global plan (codes 0/1/2, (P, P)) as RGB, scaled by nearest neighbour to ``height_px``, with the ego box
    at the scaled ``ego_pixel_uv`` (the plan's ego pixel)."""
    codes = np.asarray(plan_codes, dtype=np.uint8)
    rgb = PLAN_LUT_RGB[codes]
    rgb = cv2.resize(rgb, (height_px, height_px), interpolation=cv2.INTER_NEAREST)
    scale = height_px / codes.shape[0]
    draw_ego_box(rgb, (round(ego_pixel_uv[0] * scale), round(ego_pixel_uv[1] * scale)))
    return rgb


def caption(img: np.ndarray, text: str) -> np.ndarray:
    """``img`` with a dark strip below it holding ``text``."""
    strip = np.full((CAPTION_PX, img.shape[1], 3), 32, dtype=np.uint8)
    cv2.putText(strip, text, (4, CAPTION_PX - 7), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (235, 235, 235), 1, cv2.LINE_AA)
    return np.vstack([img, strip])


def figure6_panel(
    sample: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray], input_spec: InputSpec, text: str = ""
) -> np.ndarray:
    """Scene panel and plan panel side by side (one sample), with an optional caption; RGB uint8.

    Args:
        sample: "semantic" (S,S), "plan" (P,P), "waypoints" (H,2) of one sample.
        pred: "best_xy_m" (H,2), "modes_xy_m" (K,H,2), "mode_probs" (K,) of that sample.
        input_spec: the images' geometry.
        text: caption.
    """
    scene = scene_panel(
        sample["semantic"],
        sample.get("waypoints"),
        pred.get(BEST_XY_M),
        pred.get(MODES_XY_M),
        pred.get(MODE_PROBS),
        input_spec,
    )
    gap = np.full((scene.shape[0], 4, 3), 255, dtype=np.uint8)
    img = np.hstack([scene, gap, plan_panel(sample["plan"], scene.shape[0], input_spec.plan_ego_pixel_uv)])
    return caption(img, text) if text else img


def tile(panels: Sequence[np.ndarray], cols: int, pad_px: int = 4) -> np.ndarray:
    """Panels of equal size in a grid of ``cols`` columns, white padding; RGB uint8."""
    if not panels:
        raise ValueError("no panels to tile")
    h, w = panels[0].shape[:2]
    rows = -(-len(panels) // cols)
    cols = min(cols, len(panels))
    out = np.full((rows * (h + pad_px) - pad_px, cols * (w + pad_px) - pad_px, 3), 255, dtype=np.uint8)
    for i, p in enumerate(panels):
        r, c = divmod(i, cols)
        out[r * (h + pad_px) : r * (h + pad_px) + h, c * (w + pad_px) : c * (w + pad_px) + w] = p
    return out


def write_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an RGB uint8 image as PNG, atomically."""
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise RuntimeError(f"could not encode {path}")
    atomic_write_bytes(path, buf.tobytes())
    return Path(path)


def _save_figure(fig: object, path: str | Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


def _pyplot() -> ModuleType:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def plot_error_by_waypoint(
    gt_xy: np.ndarray, predictions: Mapping[str, np.ndarray], path: str | Path, spacing_m: float | None = None
) -> Path:
    """Mean displacement error (m) against waypoint index, one line per predictor.

    Args:
        gt_xy: (N, H, 2) ground truth, ego metres.
        predictions: name → (N, H, 2) trajectories, ego metres.
        path: PNG to write.
        spacing_m: S, to label the axis in metres ahead as well.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    h = gt_xy.shape[1]
    idx = np.arange(1, h + 1)
    for name, xy in predictions.items():
        err = np.linalg.norm(np.asarray(xy) - gt_xy, axis=-1)
        ax.plot(idx, err.mean(axis=0), marker="o", ms=3, label=name)
    n_half = (h - 1) // 2
    ax.axvline(n_half + 0.5, color="0.6", ls=":", lw=1)
    ax.text(n_half + 0.6, ax.get_ylim()[1] * 0.95, "ADE_HALF | rest", fontsize=7, color="0.4", va="top")
    ax.set_xlabel("waypoint index" + (f" (every {spacing_m:g} m)" if spacing_m else ""))
    ax.set_ylabel("mean displacement error (m)")
    ax.set_xticks(idx)
    ax.set_title(f"Error against waypoint index ({gt_xy.shape[0]} samples)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    out = _save_figure(fig, path)
    plt.close(fig)
    return out


def plot_loss_curves(curves: Mapping[str, tuple[np.ndarray, np.ndarray]], path: str | Path) -> Path:
    """Training curves: one subplot per quantity ("train/loss" and "val/loss" share the subplot "loss").

    Args:
        curves: tag → (steps (T,), values (T,)).
        path: PNG to write.
    """
    plt = _pyplot()
    groups: dict[str, list[str]] = {}
    for tag in curves:
        name = tag.split("/")[-1]
        if name not in SKIPPED_CURVES:
            groups.setdefault(name, []).append(tag)
    names = sorted(groups, key=lambda g: (CURVE_ORDER.index(g) if g in CURVE_ORDER else len(CURVE_ORDER), g))[:12]
    cols = min(3, max(1, len(names)))
    rows = -(-len(names) // cols) if names else 1
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    for ax in axes.ravel()[len(names) :]:
        ax.axis("off")
    for ax, name in zip(axes.ravel(), names, strict=False):
        for tag in sorted(groups[name]):
            steps, values = curves[tag]
            ax.plot(steps, values, marker="o" if len(steps) < 30 else None, ms=3, label=tag)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("optimiser step", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    if not names:
        axes[0, 0].text(0.5, 0.5, "no training curves found", ha="center", va="center")
        axes[0, 0].axis("off")
    fig.tight_layout()
    out = _save_figure(fig, path)
    plt.close(fig)
    return out
