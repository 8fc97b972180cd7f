"""The junction-exit part of ``tridentnet evaluate --world DIR``: the model with the route shown (the nominal
pass's outputs) and hidden (a second pass over the junction samples with :func:`~tridentnet.evaluation.
route_conditions.hide_route`), scored by :mod:`tridentnet.evaluation.exits`; figures by
:mod:`tridentnet.evaluation.exit_figures`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tridentnet.batch import MODE_PROBS, MODES_XY_M, PLAN, ROUTE_POINTS
from tridentnet.errors import InputFileError
from tridentnet.evaluation import exits as ex
from tridentnet.evaluation.multimodality import multimodality_metrics
from tridentnet.evaluation.predict import batch_indices, predict_numpy
from tridentnet.evaluation.route_conditions import hide_route
from tridentnet.progress import progress as progress_bar

#: A synthetic world's regenerated junctions are used only when each lies this close to a node of its road graph
#: (the OSM nodes are offset at most 3 m: ``tridentnet.world.synth.osm_writer.OFFSET_RANGE_M``), metres.
TRUE_JUNCTION_MATCH_M = 4.0


def load_world_junctions(world_dir: str | Path, dataset_world_id: str | None, lane_offset_m: float = ex.LANE_OFFSET_M):
    """(world, road graph, its junctions, true rates per junction or None, where the junctions came from) of the
    world a dataset was built from.

    The junctions are the synthetic world's true road network's (:func:`~tridentnet.evaluation.exits.
    junctions_of_network`) when the world can be generated again and every true junction lies within
    :data:`TRUE_JUNCTION_MATCH_M` of a junction node of its road graph; else the road graph's
    (:func:`~tridentnet.evaluation.exits.junctions_of`, exit lanes ``lane_offset_m`` right of the graph's lines).

    Raises:
        InputFileError: the world is not the dataset's (another world id).
    """
    from tridentnet.globalplan import load_road_graph
    from tridentnet.world.format import World
    from tridentnet.world.synth import true_road_network

    world = World(world_dir)
    if dataset_world_id and world.manifest.world_id != dataset_world_id:
        raise InputFileError(
            Path(world_dir),
            f"is world {world.manifest.world_id!r} but the dataset was built from {dataset_world_id!r}",
        )
    graph = load_road_graph(world.osm_path, projection=world.projection)
    junctions = ex.junctions_of(graph, lane_offset_m=lane_offset_m)
    source = "the world's road graph (roads.osm)"
    regenerated = true_road_network(world)
    if regenerated is not None and junctions:
        net, preset, seed = regenerated
        true_junctions = ex.junctions_of_network(net, lane_offset_m=lane_offset_m)
        graph_xy = np.array([j.xy_m for j in junctions])
        near = [float(np.min(np.hypot(*(graph_xy - j.xy_m).T))) <= TRUE_JUNCTION_MATCH_M for j in true_junctions]
        if true_junctions and all(near):
            junctions = true_junctions
            source = f"true road network of the synthetic world (preset {preset.name}, seed {seed}, generated again)"
    splits = world.manifest.extra.get("junction_splits") if isinstance(world.manifest.extra, dict) else None
    rates = ex.match_true_rates(junctions, splits) if splits else [None] * len(junctions)
    return world, graph, junctions, rates, source


def predict_route_hidden(
    model: object, split, indices: np.ndarray, batch_size: int, progress: bool, input_spec=None
) -> dict[str, np.ndarray]:
    """The model's modes (n, K, H, 2) ego metres and probabilities (n, K) on ``indices`` with the route hidden,
    and with an ``input_spec`` "modes_compliance" (n, K): each mode's share of waypoints on drivable classes of
    the sample's semantic crop (:func:`tridentnet.evaluation.metrics.per_sample_compliance`), and
    "gt_compliance" (n,): the same of the ground truth (the crops' own noise bounds what a mode can score)."""
    from tridentnet.evaluation.metrics import per_sample_compliance

    modes, probs, comp, gt_comp = [], [], [], []
    for chunk in progress_bar(
        batch_indices(len(indices), batch_size), desc="route hidden", unit="batch", disable=not progress, leave=False
    ):
        batch = dict(split.get(indices[chunk]))
        batch[PLAN], batch[ROUTE_POINTS] = hide_route(batch[PLAN], batch[ROUTE_POINTS])
        out = predict_numpy(model, batch)
        modes.append(out[MODES_XY_M])
        probs.append(out[MODE_PROBS])
        if input_spec is not None:
            res, uv = input_spec.semantic_resolution_m_per_px, input_spec.semantic_ego_pixel_uv
            sem = batch["semantic"]
            gt_comp.append(per_sample_compliance(batch["waypoints"], sem, res, uv))
            comp.append(
                np.stack(
                    [per_sample_compliance(out[MODES_XY_M][:, k], sem, res, uv) for k in range(len(probs[-1][0]))], 1
                )
            )
    k = 0 if not modes else modes[0].shape[1]
    out_arrays = {
        "modes_xy_m": np.concatenate(modes) if modes else np.zeros((0, k, 0, 2)),
        "mode_probs": np.concatenate(probs) if probs else np.zeros((0, k)),
    }
    if comp:
        out_arrays["modes_compliance"] = np.concatenate(comp)
        out_arrays["gt_compliance"] = np.concatenate(gt_comp)
    return out_arrays


def evaluate_exits(
    model: object,
    split,
    indices: np.ndarray,
    arrays: dict[str, np.ndarray],
    world_dir: str | Path,
    dataset_world_id: str | None,
    batch_size: int = 32,
    progress: bool = False,
    lane_offset_m: float = ex.LANE_OFFSET_M,
    input_spec=None,
) -> tuple[dict, dict]:
    """Exit metrics of a model on the samples ``indices`` of ``split`` (whose nominal outputs are ``arrays``).

    Returns:
        (the metrics, merged into ``metrics.json["multimodality"]``: ``exit_coverage`` (route hidden),
        ``routed_exit_rate`` (route shown), ``exit_entropy_route_shown_nats`` / ``_hidden_nats``,
        ``no_exit_share_route_shown`` / ``_hidden`` (the mean probability of the modes that take no exit), the
        same metrics in the other condition under ``exits_route_shown`` / ``exits_route_hidden``,
        ``exit_calibration_error``, ``exit_ece``, ``exit_reliability``, per-junction mean exit probabilities
        (and no-exit shares), and ``route_hidden``: minADE_K and the other mixture metrics of the junction
        samples with the route hidden, and with ``input_spec`` the road compliance of their modes with
        p ≥ 0.05 (``mode_compliance``: mean share of waypoints on drivable classes; ``modes_fully_compliant``:
        share of those modes with every waypoint on them; ``ground_truth_fully_compliant``: the share of these
        samples' ground truths with every waypoint on them, the ceiling the crops' noise sets);
        the figure data: junctions, samples, world-frame modes and probabilities in both conditions).
    """
    world, graph, junctions, rates, source = load_world_junctions(world_dir, dataset_world_id, lane_offset_m)
    pose = np.asarray(split.frames("pose_xy_m"))[indices]
    yaw = np.asarray(split.frames("pose_yaw_rad"))[indices]
    gt_w = ex.world_from_ego(arrays["gt_xy_m"], pose, yaw)
    js = ex.find_junction_samples(junctions, gt_w, pose, yaw)
    if len(js.index) == 0:
        return {"n_junction_samples": 0, "junction_geometry_source": source}, {}
    sel = js.index
    hidden = predict_route_hidden(model, split, indices[sel], batch_size, progress, input_spec)
    shown_w = ex.world_from_ego(arrays["modes_xy_m"][sel], pose[sel], yaw[sel])
    hidden_w = ex.world_from_ego(hidden["modes_xy_m"], pose[sel], yaw[sel])
    exits_shown = ex.mode_exits(junctions, js, shown_w)
    exits_hidden = ex.mode_exits(junctions, js, hidden_w)
    m_shown = ex.exit_metrics(js, exits_shown, arrays["mode_probs"][sel])
    m_hidden = ex.exit_metrics(js, exits_hidden, hidden["mode_probs"])
    cal = ex.calibration(js, exits_hidden, hidden["mode_probs"], rates)
    width = max(len(j.exits) for j in junctions)
    p_hidden = ex.exit_probabilities(exits_hidden, hidden["mode_probs"], width)
    p_shown = ex.exit_probabilities(exits_shown, arrays["mode_probs"][sel], width)
    coverage_hidden = ex.sample_coverage(js, exits_hidden, hidden["mode_probs"])
    per_junction = {}
    for j in np.unique(js.junction):
        m = js.junction == j
        J = junctions[j]
        legal = sorted({e for s in np.flatnonzero(m) for e in js.legal[s]})
        rate_error = [abs(p_hidden[m, e] - r).mean() for e, r in rates[j].items()] if rates[j] else []
        per_junction[f"node_{J.node}"] = {
            "xy_m": [round(float(v), 2) for v in J.xy_m],
            "n_samples": int(m.sum()),
            "exit_coverage_route_hidden": float(coverage_hidden[m].mean()),
            **({"exit_calibration_error": float(np.mean(rate_error))} if rate_error else {}),
            "p_no_exit_route_hidden": float(1.0 - p_hidden[m].sum(axis=1).mean()),
            "p_no_exit_route_shown": float(1.0 - p_shown[m].sum(axis=1).mean()),
            "exits": {
                J.labels[e]: {
                    "taken_share": float(np.mean(js.taken[m] == e)),
                    "p_route_hidden": float(p_hidden[m, e].mean()),
                    "p_route_shown": float(p_shown[m, e].mean()),
                    **({"true_rate": rates[j][e]} if rates[j] and e in rates[j] else {}),
                }
                for e in legal
            },
        }
    doc: dict[str, Any] = {
        "exit_coverage": m_hidden["exit_coverage"],
        "routed_exit_rate": m_shown["routed_exit_rate"],
        "exit_entropy_route_shown_nats": m_shown["exit_entropy_nats"],
        "exit_entropy_route_hidden_nats": m_hidden["exit_entropy_nats"],
        "no_exit_share_route_shown": m_shown["no_exit_share"],
        "no_exit_share_route_hidden": m_hidden["no_exit_share"],
        "exit_calibration_error": cal["exit_calibration_error"],
        "exit_ece": cal["exit_ece"],
        "n_junction_samples": int(len(sel)),
        "n_calibration_samples": cal["n_calibration_samples"],
        "exits_route_shown": m_shown,
        "exits_route_hidden": m_hidden,
        "exit_reliability": cal["reliability"],
        "junctions": per_junction,
        "route_hidden": multimodality_metrics(arrays["gt_xy_m"][sel], hidden["modes_xy_m"], hidden["mode_probs"]),
        "world": str(world.manifest.name),
        "junction_geometry_source": source,
    }
    if "modes_compliance" in hidden:
        likely = hidden["mode_probs"] >= 0.05
        c = hidden["modes_compliance"][likely]
        doc["route_hidden"]["mode_compliance"] = float(c.mean())
        doc["route_hidden"]["modes_fully_compliant"] = float(np.mean(c >= 1.0))
        doc["route_hidden"]["ground_truth_fully_compliant"] = float(np.mean(hidden["gt_compliance"] >= 1.0))
    figure = {
        "graph": graph,
        "junctions": junctions,
        "samples": js,
        "gt_world_xy": gt_w[sel],
        "pose_xy_m": pose[sel],
        "shown": (shown_w, arrays["mode_probs"][sel]),
        "hidden": (hidden_w, hidden["mode_probs"]),
        "reliability": cal["reliability"],
    }
    return doc, figure
