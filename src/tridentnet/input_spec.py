"""The model's input contract, defined once: :class:`InputSpec`.

A dataset is built to an ``InputSpec`` (``BuildConfig.input_spec``), its manifest stores it whole
(``manifest["input_spec"]``, read back by ``DatasetReader.input_spec``), a checkpoint carries the spec of the data
it was trained on (``meta["input_spec"]``), and everything that makes or reads model inputs takes it: the per-frame
inputs (:class:`tridentnet.data.frame_inputs.FrameInputs`), :class:`tridentnet.inference.OnlinePlanner`, and
evaluation's robustness warps, road compliance and figures. Nothing else holds an image size or a resolution.

Frames: both images are heading-up and ego-centric (ego x forward = up the image, ego y left = image left), the
ego origin (rear axle) at pixel ``*_ego_pixel_uv`` = (column, row), pixel centres at integer coordinates.

Files written before the spec existed (dataset manifests with ``images``/``route_points`` sections only, and
version-1 checkpoints with a flat ``meta["data_spec"]``) are read by :func:`input_spec_from_legacy`, the one
place that knows what those older files left unsaid.

This module is a torch-free leaf: it imports only the standard library and :mod:`tridentnet.errors`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from tridentnet.errors import TridentnetError


@dataclass(frozen=True)
class InputSpec:
    """Sizes, resolutions and layouts of the model's inputs, and the replanning rule that makes them.

    The defaults are the dataset builder's (the paper's sizes).

    Attributes:
        semantic_size_px: side S of the square semantic crop (class ids), pixels.
        semantic_resolution_m_per_px: its resolution, metres per pixel.
        semantic_ego_pixel_uv: (u, v) pixel of the ego origin in the crop; None → (S // 2, S // 2).
        plan_size_px: side P of the square global-plan raster (codes 0 background / 1 road / 2 route), pixels.
        plan_resolution_m_per_px: its resolution, metres per pixel.
        plan_ego_pixel_uv: (u, v) pixel of the ego origin in the plan; None → (P // 2, P // 2).
        route_points_each: route points on each side of the ego (rows = 2 · route_points_each).
        route_points_spacing_m: spacing of the route points along the route, metres.
        reroute_distance_m: a new route is computed when the GPS pose is farther than this from the route, metres.
        retry_frames: after a routing failure, routing is retried this many frames later (10 Hz frames).
    """

    semantic_size_px: int = 400
    semantic_resolution_m_per_px: float = 0.2
    semantic_ego_pixel_uv: tuple[int, int] | None = None
    plan_size_px: int = 200
    plan_resolution_m_per_px: float = 0.5
    plan_ego_pixel_uv: tuple[int, int] | None = None
    route_points_each: int = 25
    route_points_spacing_m: float = 2.0
    reroute_distance_m: float = 15.0
    retry_frames: int = 10

    def __post_init__(self) -> None:
        for name in ("semantic_size_px", "plan_size_px", "route_points_each", "retry_frames"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise TridentnetError(f"input spec: {name} must be a positive integer, got {value!r}")
        for name in (
            "semantic_resolution_m_per_px",
            "plan_resolution_m_per_px",
            "route_points_spacing_m",
            "reroute_distance_m",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise TridentnetError(f"input spec: {name} must be a positive number, got {value!r}")
            object.__setattr__(self, name, float(value))
        for prefix in ("semantic", "plan"):
            size = getattr(self, f"{prefix}_size_px")
            key = f"{prefix}_ego_pixel_uv"
            uv = getattr(self, key)
            if uv is None:
                uv = (size // 2, size // 2)
            try:
                u, v = (int(c) for c in uv)
                ok = all(float(c) == int(c) for c in uv)
            except (TypeError, ValueError):
                raise TridentnetError(f"input spec: {key} must be two integer pixels (u, v), got {uv!r}") from None
            if not ok or not (0 <= u < size and 0 <= v < size):
                raise TridentnetError(f"input spec: {key} {tuple(uv)} must be integer pixels inside {size} × {size}")
            object.__setattr__(self, key, (u, v))

    @property
    def route_points_rows(self) -> int:
        """Rows of the structured route points: 2 · route_points_each."""
        return 2 * self.route_points_each

    @property
    def semantic_extent_m(self) -> float:
        """Side of the semantic crop on the ground, metres."""
        return self.semantic_size_px * self.semantic_resolution_m_per_px

    def to_dict(self) -> dict[str, Any]:
        """The spec as JSON-ready primitives (pixels as lists); :meth:`from_dict` reads it back."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "input spec") -> InputSpec:
        """Read :meth:`to_dict`'s output back, strictly.

        Args:
            data: the mapping (e.g. ``manifest["input_spec"]``).
            where: what to name in a message (a file path).

        Raises:
            TridentnetError: ``data`` is not a mapping, lacks a key or has one this version does not know (each
                named), or a value is invalid.
        """
        if not isinstance(data, Mapping):
            raise TridentnetError(f"{where}: input_spec must be a mapping, got {type(data).__name__}")
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in data]
        unknown = sorted(str(k) for k in data if k not in names)
        if missing or unknown:
            parts = ([f"lacks {', '.join(missing)}"] if missing else []) + (
                [f"has unknown {', '.join(unknown)}"] if unknown else []
            )
            raise TridentnetError(f"{where}: input_spec " + "; ".join(parts))
        values = {n: data[n] for n in names}
        for key in ("semantic_ego_pixel_uv", "plan_ego_pixel_uv"):
            if isinstance(values[key], list):
                values[key] = tuple(values[key])
        try:
            return cls(**values)
        except TridentnetError as exc:
            raise TridentnetError(f"{where}: {exc}") from None

    def differences(self, other: InputSpec) -> list[str]:
        """``"name a vs b"`` for each field where ``other`` differs (floats to 1e-9), in field order."""
        out = []
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            same = abs(a - b) <= 1e-9 if isinstance(a, float) else a == b
            if not same:
                out.append(f"{f.name} {a} vs {b}")
        return out


#: What files written before the spec existed did not record, because it was fixed then: the route-point
#: spacing (2 m), the reroute distance (15 m), the retry after a routing failure (10 frames) and the ego pixel
#: (the image centre, size // 2) — the builder's values of that time, which are also :class:`InputSpec`'s defaults.
LEGACY_ROUTE_POINTS_SPACING_M = 2.0
LEGACY_REROUTE_DISTANCE_M = 15.0
LEGACY_RETRY_FRAMES = 10


def input_spec_from_legacy(record: Mapping[str, Any], where: str) -> InputSpec:
    """The :class:`InputSpec` of a dataset manifest or checkpoint written before the spec was stored whole.

    Two legacy forms are read:

    - a dataset manifest (``images.semantic`` / ``images.plan`` with ``shape_hw``, ``resolution_m_per_px`` and
      optionally ``ego_pixel_uv``; ``route_points.n_each`` / ``spacing_m``; ``build.reroute_distance_m``);
    - a version-1 checkpoint's flat ``meta["data_spec"]`` (``semantic_size_px``, ``semantic_resolution_m_per_px``,
      ``plan_size_px``, ``plan_resolution_m_per_px``, ``route_points_rows``).

    Sizes and resolutions must be present (a file without them is refused, naming the missing key); what those
    files never recorded takes the fixed values of their time (``LEGACY_*`` above; ego pixel at size // 2).

    Args:
        record: the manifest, or the checkpoint's ``data_spec``.
        where: the file, for messages.

    Raises:
        TridentnetError: a size or resolution is missing or invalid.
    """

    def need(mapping: Mapping[str, Any], key: str, label: str) -> Any:
        if not isinstance(mapping, Mapping) or key not in mapping:
            raise TridentnetError(f"{where}: has no input_spec and its legacy {label} is missing")
        return mapping[key]

    try:
        if "images" in record:
            images = record["images"]
            sem, plan = need(images, "semantic", "images.semantic"), need(images, "plan", "images.plan")
            rp = record.get("route_points", {})
            build = record.get("build", {}) if isinstance(record.get("build"), Mapping) else {}
            values = {
                "semantic_size_px": int(need(sem, "shape_hw", "images.semantic.shape_hw")[0]),
                "semantic_resolution_m_per_px": float(
                    need(sem, "resolution_m_per_px", "images.semantic.resolution_m_per_px")
                ),
                "semantic_ego_pixel_uv": tuple(sem["ego_pixel_uv"]) if "ego_pixel_uv" in sem else None,
                "plan_size_px": int(need(plan, "shape_hw", "images.plan.shape_hw")[0]),
                "plan_resolution_m_per_px": float(need(plan, "resolution_m_per_px", "images.plan.resolution_m_per_px")),
                "plan_ego_pixel_uv": tuple(plan["ego_pixel_uv"]) if "ego_pixel_uv" in plan else None,
                "route_points_each": int(need(rp, "n_each", "route_points.n_each")),
                "route_points_spacing_m": float(rp.get("spacing_m", LEGACY_ROUTE_POINTS_SPACING_M)),
                "reroute_distance_m": float(build.get("reroute_distance_m", LEGACY_REROUTE_DISTANCE_M)),
                "retry_frames": LEGACY_RETRY_FRAMES,
            }
        else:
            rows = int(need(record, "route_points_rows", "data_spec.route_points_rows"))
            values = {
                "semantic_size_px": int(need(record, "semantic_size_px", "data_spec.semantic_size_px")),
                "semantic_resolution_m_per_px": float(
                    need(record, "semantic_resolution_m_per_px", "data_spec.semantic_resolution_m_per_px")
                ),
                "plan_size_px": int(need(record, "plan_size_px", "data_spec.plan_size_px")),
                "plan_resolution_m_per_px": float(
                    need(record, "plan_resolution_m_per_px", "data_spec.plan_resolution_m_per_px")
                ),
                "route_points_each": rows // 2,
                "route_points_spacing_m": LEGACY_ROUTE_POINTS_SPACING_M,
                "reroute_distance_m": LEGACY_REROUTE_DISTANCE_M,
                "retry_frames": LEGACY_RETRY_FRAMES,
            }
    except (TypeError, ValueError, IndexError, KeyError) as exc:
        raise TridentnetError(f"{where}: unreadable legacy image/route-point description ({exc})") from None
    try:
        return InputSpec(**values)
    except TridentnetError as exc:
        raise TridentnetError(f"{where}: {exc}") from None
