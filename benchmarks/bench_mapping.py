"""Semantic mapping from simulated camera + LiDAR (``tridentnet.sensors``): map quality, throughput, memory.

1. Campus (a crop of the built-in campus, seed 0): every drive's frames inside the crop are scanned by the default
   rig (VLP-16-like LiDAR, 1280 × 720 forward camera) with the default noisy segmenter; the built map is compared
   with the campus's true geometry drawn without map noise. Per-class IoU and mIoU over the cells the sensors
   observed (a class predicted where the truth is "other" counts against it), for the confusion-matrix Bayes update
   and for a majority vote over the same labelled points; the coverage of a 10 m corridor around the drives; scans/s
   (pipeline time per scan, each mapping process) and scans per CPU-second (the rate one dedicated core sustains,
   which the wall clock of a shared machine hides); count memory against the dense equivalent. Each map is decided
   twice from the same counts: with the spatial support rule (the default, ``MappingConfig.min_support``) and without
   it (``without_support``, the previous release's rule), and the crosswalk's errors are sorted by cause
   (``crosswalk_errors``: false crosswalk cells by their distance to a true one, missed crosswalk cells by what the
   map says there).
2. Real LiDAR: the two sweeps of AV2 log 7fab2350 (real extrinsics, real ground surface), labelled through the
   seven ring cameras by the noisy oracle from the rasterised vector map; IoU against that raster, and
   ``docs/figures/mapping_av2_lidar.png`` (vector map | labelled points | built patch).

``--ablate`` (with ``--no-av2 --name mapping_ablation``) maps the same crop once per suspected cause of lost
crosswalk cells — no border blur, a perfect crosswalk confusion row, a perfect segmenter with and without blur, a
10 m range, one count per (scan, cell, label) — and reports each one's IoU with and without the support rule.

Usage: ``python benchmarks/bench_mapping.py [--crop-m 500] [--ablate]``. The machine's load average is recorded: figures
measured on a loaded machine are slower than on a quiet one.
"""

from __future__ import annotations

import argparse
import os
import resource
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from _common import SHARED_DATA, write_result
from tridentnet.scene.classes import CLASS_NAMES, CROSSWALK, NUM_CLASSES, UNKNOWN, colorize
from tridentnet.scene.semantic_map import SemanticMap
from tridentnet.sensors.build import MappingConfig, sensor_map
from tridentnet.world.format import DriveLog

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
AV2_LOG = SHARED_DATA / "av2" / "7fab2350-7eaf-3b7e-a39d-6937a4c1bede"
GOALS = {"road": 0.9, "crosswalk": 0.8, "sidewalk": 0.8, "lane_marking": 0.6, "vegetation": 0.7}


def iou_per_class(pred: np.ndarray, truth: np.ndarray, region: np.ndarray, classes: list[int]) -> dict[str, float]:
    """IoU of each class over ``region`` (cells where both maps are compared)."""
    out = {}
    for c in classes:
        p, t = (pred == c) & region, (truth == c) & region
        union = int((p | t).sum())
        out[CLASS_NAMES[c]] = round(float((p & t).sum()) / union, 4) if union else None
    return out


def crop_map(smap: SemanticMap, x0: float, y0: float, size_m: float) -> SemanticMap:
    """The north-up square [x0, x0 + size] × [y0, y0 + size] of ``smap``."""
    m = smap.pixel_from_local
    u0, v0 = int(round(m[0, 0] * x0 + m[0, 2])), int(round(m[1, 1] * (y0 + size_m) + m[1, 2]))
    n = int(round(size_m / smap.resolution_m_per_px))
    ids = np.ascontiguousarray(smap.class_ids[v0 : v0 + n, u0 : u0 + n])
    x_min, y_max = (u0 - m[0, 2]) / m[0, 0], (v0 - m[1, 2]) / m[1, 1]
    return SemanticMap.north_up(ids, x_min, y_max, smap.resolution_m_per_px, smap.world_id)


def clip_drive(d: DriveLog, box: tuple[float, float, float, float]) -> DriveLog | None:
    inside = (d.xy_m[:, 0] > box[0]) & (d.xy_m[:, 0] < box[2]) & (d.xy_m[:, 1] > box[1]) & (d.xy_m[:, 1] < box[3])
    if inside.sum() < 10:
        return None
    i = np.flatnonzero(inside)
    return DriveLog(
        d.drive_id, d.t_s[i], d.xy_m[i], d.yaw_rad[i], d.speed_mps[i], d.gps_xy_m[i], d.gps_yaw_rad[i], d.xy_m[i[-1]]
    )


def corridor(smap: SemanticMap, drives: list[DriveLog], radius_m: float) -> np.ndarray:
    mask = np.full(smap.shape_hw, 255, np.uint8)
    for d in drives:
        uv = np.round(cv2.transform(d.xy_m[None], smap.pixel_from_local[:2])[0]).astype(np.int32)
        cv2.polylines(mask, [uv.reshape(-1, 1, 2)], False, 0, 1)
    return cv2.distanceTransform(mask, cv2.DIST_L2, 5) * smap.resolution_m_per_px <= radius_m


def campus_crop(crop_m: float) -> tuple[SemanticMap, list[DriveLog]]:
    """The true map of the campus's central ``crop_m`` square and the drives' frames well inside it."""
    from tridentnet.world.synth import _rng, generate_world
    from tridentnet.world.synth.semantic_raster import rasterize

    world = generate_world("campus", seed=0, progress=False)
    truth_full = rasterize(world.network, world.preset, _rng(0, 2), world.manifest.world_id, noise=False)
    x0, y0, x1, y1 = truth_full.extent_local_m()
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    truth = crop_map(truth_full, cx - crop_m / 2, cy - crop_m / 2, crop_m)
    del truth_full
    bx0, by0, bx1, by1 = truth.extent_local_m()
    box = (bx0 + 25.0, by0 + 25.0, bx1 - 25.0, by1 - 25.0)  # poses whose 20 m range stays on the crop
    drives = [c for c in (clip_drive(d, box) for d in world.drives) if c is not None]
    return truth, drives


def campus(crop_m: float, config: MappingConfig) -> dict:
    t0 = time.perf_counter()
    truth, drives = campus_crop(crop_m)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    built, mapper, stats = sensor_map(truth, drives, config, progress=True)
    wall_s = time.perf_counter() - t0
    q = map_quality(mapper, truth)
    observed = mapper.counts.sum(axis=-1) > 0
    near = corridor(truth, drives, 10.0)
    _figure_campus(truth, built, mapper, drives)
    dense_bytes = int(np.prod(mapper.shape_hw)) * NUM_CLASSES * 4
    return {
        "crop_m": crop_m,
        "crop_extent_local_m": [round(v, 1) for v in truth.extent_local_m()],
        "map_px": list(truth.shape_hw),
        "drives": len(drives),
        "frames": int(sum(len(d) for d in drives)),
        "scans": stats.scans,
        "points_per_scan": round(stats.points / max(stats.scans, 1)),
        "labelled_points_per_scan": round(stats.labelled_points / max(stats.scans, 1)),
        "scans_per_s_pipeline": round(stats.scans / stats.seconds, 2),
        "ms_per_scan_pipeline": round(1e3 * stats.seconds / stats.scans, 1),
        "scans_per_cpu_s_pipeline": round(stats.scans / stats.cpu_seconds, 2),
        "cpu_ms_per_scan_pipeline": round(1e3 * stats.cpu_seconds / stats.scans, 1),
        "wall_s_incl_object_placement": round(wall_s, 1),
        "setup_s": round(setup_s, 1),
        **q,
        "goals": GOALS,
        "observed_cells": int(observed.sum()),
        "corridor_10m_coverage": round(float((observed & near).sum() / near.sum()), 4),
        "count_memory_mib": round(mapper.memory_bytes() / 2**20, 1),
        "dense_count_memory_mib": round(dense_bytes / 2**20, 1),
        "config": {k: getattr(config, k) for k in config.__dataclass_fields__},
    }


def _miou(iou: dict[str, float | None]) -> float:
    return round(float(np.mean([v for v in iou.values() if v is not None])), 4)


def crosswalk_errors(pred: np.ndarray, truth: np.ndarray, observed: np.ndarray) -> dict:
    """Where crosswalk cells are lost or invented: false crosswalk cells by distance to the nearest true crosswalk
    cell (≤ 0.25 m: at a stripe's border; 0.25–5 m: in or beside a crossing, e.g. the road between stripes;
    > 5 m: nowhere near one), and the map's class at missed crosswalk cells."""
    cw = truth == CROSSWALK
    dist_m = cv2.distanceTransform((~cw).astype(np.uint8), cv2.DIST_L2, 5) * 0.2
    fp = (pred == CROSSWALK) & ~cw & observed
    fn = cw & (pred != CROSSWALK) & observed
    return {
        "true_positive_cells": int(((pred == CROSSWALK) & cw & observed).sum()),
        "false_cells_at_border_le_0.25m": int((fp & (dist_m <= 0.25)).sum()),
        "false_cells_0.25_to_5m": int((fp & (dist_m > 0.25) & (dist_m <= 5.0)).sum()),
        "false_cells_beyond_5m": int((fp & (dist_m > 5.0)).sum()),
        "false_cells_by_true_class": {CLASS_NAMES[c]: int((fp & (truth == c)).sum()) for c in range(NUM_CLASSES)},
        "missed_cells_by_map_class": {CLASS_NAMES[c]: int((fn & (pred == c)).sum()) for c in range(NUM_CLASSES)},
    }


def labelled_quality(pred: np.ndarray, truth: np.ndarray) -> dict[str, float | None]:
    """IoU of each class over the cells the map labels (not "other"): what a map file alone allows (a world's
    semantic.png does not say which "other" cells were observed)."""
    return iou_per_class(pred, truth, pred != UNKNOWN, list(range(1, NUM_CLASSES)))


def campus_world(world_dir: Path) -> dict:
    """A whole campus world built with ``world synth --preset campus --seed 0 --map-source sensors``: its map
    against the campus's true geometry drawn without map noise (same grid), over the labelled cells."""
    from tridentnet.world.format import World
    from tridentnet.world.synth import _rng, generate_world
    from tridentnet.world.synth.semantic_raster import rasterize

    world = World(world_dir)
    built = world.semantic_map
    synth = generate_world("campus", seed=0, progress=False)
    truth = rasterize(synth.network, synth.preset, _rng(0, 2), synth.manifest.world_id, noise=False)
    if built.shape_hw != truth.shape_hw or not np.allclose(built.pixel_from_local, truth.pixel_from_local):
        raise SystemExit(f"{world_dir}: not the campus seed 0 grid")
    drives = [world.load_drive(d) for d in world.drive_ids()]
    iou = labelled_quality(built.class_ids, truth.class_ids)
    near = corridor(truth, drives, 10.0)
    return {
        "world": str(world_dir),
        "map_px": list(built.shape_hw),
        "drives": len(drives),
        "frames": int(sum(len(d) for d in drives)),
        "sensor_scans": world.manifest.extra.get("sensor_scans"),
        "iou_over_labelled_cells": iou,
        "miou_over_labelled_cells": _miou(iou),
        "labelled_cells": int((built.class_ids != UNKNOWN).sum()),
        "corridor_10m_labelled": round(float(((built.class_ids != UNKNOWN) & near).sum() / near.sum()), 4),
    }


def map_quality(mapper, truth: SemanticMap) -> dict:
    """IoU of the Bayes update and of the majority vote, with and without the support rule, from one set of
    counts; the crosswalk's errors for both Bayes maps."""
    observed = mapper.counts.sum(axis=-1) > 0
    classes = list(range(1, NUM_CLASSES))
    out: dict = {}
    keep = mapper.min_support
    for key, k in (("", keep), ("without_support", 0)):
        mapper.min_support = k
        bayes = mapper.to_semantic_map().class_ids
        vote = mapper.majority_vote_map().class_ids
        b_iou = iou_per_class(bayes, truth.class_ids, observed, classes)
        v_iou = iou_per_class(vote, truth.class_ids, observed, classes)
        part = {
            "iou_bayes_over_labelled_cells": labelled_quality(bayes, truth.class_ids),
            "iou_bayes": b_iou,
            "miou_bayes": _miou(b_iou),
            "iou_majority_vote": v_iou,
            "miou_majority_vote": _miou(v_iou),
            "crosswalk_errors": crosswalk_errors(bayes, truth.class_ids, observed),
        }
        if key:
            out[key] = {"min_support": 0, **part}
        else:
            out.update({"support_px": mapper.support_px, "min_support": k, **part})
    mapper.min_support = keep
    return out


def ablate(crop_m: float, config: MappingConfig) -> dict:
    """One map of the crop per suspected cause of lost crosswalk cells (see the module docstring)."""
    from tridentnet.scene.classes import NUM_CLASSES as C
    from tridentnet.sensors.build import map_drives, oracle_pipelines, scene_for_world
    from tridentnet.sensors.segmenter import segmenter_confusion

    truth, drives = campus_crop(crop_m)
    base = segmenter_confusion()
    perfect_row = base.copy()
    perfect_row[CROSSWALK] = np.eye(C)[CROSSWALK]
    perfect = np.eye(C) * 0.999 + 0.001 / C
    perfect /= perfect.sum(axis=1, keepdims=True)
    variants = {
        "default": (config, base),
        "no_border_blur": (replace(config, blur_sigma_px=0.0), base),
        "perfect_crosswalk_row": (config, perfect_row),
        "perfect_segmenter": (config, perfect),
        "perfect_segmenter_no_blur": (replace(config, blur_sigma_px=0.0), perfect),
        "range_10m": (replace(config, max_range_m=10.0), base),
        "once_per_scan_cell_label": (replace(config, once_per_cell=True), base),
    }
    out: dict = {
        "crop_m": crop_m,
        "note": "segmenter variants change the labels drawn; the map's update always "
        "uses the default confusion matrix and prior",
    }
    for name, (cfg, seg_confusion) in variants.items():
        scene = scene_for_world(truth, drives, cfg.seed)
        mapper, stats = map_drives(
            scene, drives, oracle_pipelines(None, None, cfg, seg_confusion), base, progress=False, seed=cfg.seed
        )
        q = map_quality(mapper, truth)
        cw = truth.class_ids == CROSSWALK
        near = corridor(truth, drives, 10.0)
        observed = mapper.counts.sum(axis=-1) > 0
        out[name] = {
            "scans": stats.scans,
            "crosswalk_coverage_10m_corridor": round(
                float((cw & near & observed).sum() / max((cw & near).sum(), 1)), 4
            ),
            **q,
        }
        print(name, q["iou_bayes"], "without support", q["without_support"]["iou_bayes"], flush=True)
    return out


def _figure_campus(truth: SemanticMap, built: SemanticMap, mapper, drives: list[DriveLog]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _, conf = mapper.class_and_confidence()
    # A 120 m window around the busiest observed spot.
    obs = conf > 0
    h, w = obs.shape
    n = int(120 / truth.resolution_m_per_px)
    dens = cv2.boxFilter(obs.astype(np.float32), -1, (n, n))
    v, u = np.unravel_index(int(dens.argmax()), dens.shape)
    v0, u0 = int(np.clip(v - n // 2, 0, h - n)), int(np.clip(u - n // 2, 0, w - n))
    sl = np.s_[v0 : v0 + n, u0 : u0 + n]
    fig, ax = plt.subplots(1, 3, figsize=(15, 5.3))
    ax[0].imshow(colorize(truth.class_ids[sl]))
    ax[0].set_title("truth (campus geometry, no map noise)")
    ax[1].imshow(colorize(built.class_ids[sl]))
    ax[1].set_title("built from camera + LiDAR (black: unseen / other)")
    im = ax[2].imshow(conf[sl] / 255.0, cmap="magma", vmin=0, vmax=1)
    ax[2].set_title("posterior confidence")
    fig.colorbar(im, ax=ax[2], fraction=0.046)
    for a in ax:
        a.set_xticks([])
        a.set_yticks([])
    fig.suptitle("tridentnet map build: 120 m of the campus at 0.2 m/px")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURES / "mapping_campus.png", dpi=90)
    plt.close(fig)


def av2(config: MappingConfig) -> dict | None:
    if not (AV2_LOG / "sensors" / "lidar").is_dir():
        print(f"skipping AV2: {AV2_LOG} is absent")
        return None
    from tridentnet.sensors.av2_lidar import map_av2_log

    r = map_av2_log(AV2_LOG, config)
    built = r.mapper.to_semantic_map()
    observed = r.mapper.counts.sum(axis=-1) > 0
    iou = iou_per_class(built.class_ids, r.truth.class_ids, observed, [1, 2, 3])
    iou["other"] = iou_per_class(built.class_ids, r.truth.class_ids, observed, [UNKNOWN])["unknown"]
    keep, r.mapper.min_support = r.mapper.min_support, 0
    plain = r.mapper.to_semantic_map().class_ids
    r.mapper.min_support = keep
    iou_plain = iou_per_class(plain, r.truth.class_ids, observed, [1, 2, 3])
    iou_plain["other"] = iou_per_class(plain, r.truth.class_ids, observed, [UNKNOWN])["unknown"]
    _figure_av2(r, built)
    return {
        "log": AV2_LOG.name,
        "sweeps": r.stats.scans,
        "points_per_sweep": round(r.stats.points / r.stats.scans),
        "ground_points_within_range_per_sweep": round(r.stats.ground_points / r.stats.scans),
        "labelled_points_per_sweep": round(r.stats.labelled_points / r.stats.scans),
        "cameras": list(r.cameras),
        "observed_cells": int(observed.sum()),
        "ms_per_sweep": round(1e3 * r.stats.seconds / r.stats.scans, 1),
        "cpu_ms_per_sweep": round(1e3 * r.stats.cpu_seconds / r.stats.scans, 1),
        "iou_vs_rasterised_vector_map": iou,
        "iou_vs_rasterised_vector_map_without_support": iou_plain,
        "agreement": round(float((built.class_ids == r.truth.class_ids)[observed].mean()), 4),
    }


def _figure_av2(r, built: SemanticMap) -> None:
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tridentnet.scene.classes import PALETTE_RGB

    c = r.ego_xy_city_m.mean(axis=0)
    half = 20.0
    vm = json.loads(next((AV2_LOG / "map").glob("log_map_archive_*.json")).read_text())
    fig, ax = plt.subplots(1, 3, figsize=(16, 5.6))
    a = ax[0]
    for da in vm["drivable_areas"].values():
        p = np.array([[q["x"], q["y"]] for q in da["area_boundary"]])
        a.fill(p[:, 0], p[:, 1], color=(0.8, 0.8, 0.8), lw=0)
    for pc in vm["pedestrian_crossings"].values():
        p = np.array([[q["x"], q["y"]] for q in pc["edge1"] + pc["edge2"][::-1]])
        a.fill(p[:, 0], p[:, 1], color=np.array(PALETTE_RGB[3]) / 255, alpha=0.8, lw=0)
    for ls in vm["lane_segments"].values():
        for side in ("left", "right"):
            p = np.array([[q["x"], q["y"]] for q in ls[f"{side}_lane_boundary"]])
            mark = ls.get(f"{side}_lane_mark_type", "NONE")
            painted = not mark.startswith(("NONE", "UNKNOWN"))
            a.plot(
                p[:, 0],
                p[:, 1],
                color="k" if painted else "0.55",
                lw=1.0 if painted else 0.5,
                ls="-" if painted else ":",
            )
    a.set_title("AV2 vector map (painted / virtual lane lines, crossings)", fontsize=10)
    a = ax[1]
    lut = np.array([PALETTE_RGB[i] for i in range(NUM_CLASSES)]) / 255.0
    lut[UNKNOWN] = (0.35, 0.35, 0.35)
    a.scatter(r.labelled_xy_city_m[:, 0], r.labelled_xy_city_m[:, 1], s=0.3, c=lut[r.labels])
    a.set_facecolor("black")
    a.set_title(f"{len(r.labels)} real ground points, oracle labels via 7 cameras", fontsize=10)
    a = ax[2]
    x_min, y_min, x_max, y_max = built.extent_local_m()
    a.imshow(colorize(built.class_ids), extent=(x_min, x_max, y_min, y_max))
    a.set_title("built patch, 0.2 m/px (black: unseen or other)", fontsize=10)
    for a in ax:
        a.plot(*r.ego_xy_city_m.T, "r^", ms=6)
        a.set_xlim(c[0] - half, c[0] + half)
        a.set_ylim(c[1] - half, c[1] + half)
        a.set_aspect("equal")
        a.tick_params(labelsize=7)
    fig.suptitle(f"Real LiDAR (AV2 log {AV2_LOG.name[:8]}, {r.stats.scans} sweeps), city frame, metres")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURES / "mapping_av2_lidar.png", dpi=90)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--crop-m", type=float, default=500.0, help="side of the campus crop, metres")
    ap.add_argument("--max-range", type=float, default=None, help="mapping range, metres (default: the pipeline's)")
    ap.add_argument("--blur", type=float, default=None, help="segmenter border blur, pixels (default: the pipeline's)")
    ap.add_argument("--no-av2", action="store_true", help="skip the real-LiDAR part")
    ap.add_argument("--ablate", action="store_true", help="map the crop once per suspected cause (no campus figures)")
    ap.add_argument(
        "--campus-world",
        type=Path,
        default=None,
        help="only score this world (world synth --preset campus --seed 0 --map-source sensors) against the truth",
    )
    ap.add_argument("--name", default="mapping", help="result name (benchmarks/results/NAME.json)")
    args = ap.parse_args()
    config = MappingConfig()
    if args.max_range is not None:
        config = replace(config, max_range_m=args.max_range)
    if args.blur is not None:
        config = replace(config, blur_sigma_px=args.blur)
    load_before = os.getloadavg()
    figures = {"load_average_1_5_15_before": [round(v, 2) for v in load_before]}
    if args.campus_world is not None:
        figures["campus_world"] = campus_world(args.campus_world)
    elif args.ablate:
        figures["ablation"] = ablate(args.crop_m, config)
    else:
        figures["campus"] = campus(args.crop_m, config)
        figures["av2_real_lidar"] = None if args.no_av2 else av2(config)
    figures["load_average_1_5_15_after"] = [round(v, 2) for v in os.getloadavg()]
    figures["peak_rss_mib"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    figures["note"] = (
        "Measured on the shared 2-core development machine under the load average recorded here; "
        "throughput on a quiet machine is higher."
    )
    write_result(args.name, figures)


if __name__ == "__main__":
    main()
