"""Junction exits: which legal exit each mode takes, and the metrics of ``metrics.json["multimodality"]`` built on
it (pure numpy, no torch).

**Junctions and legal exits** come from the world's road graph (``roads.osm``, :class:`~tridentnet.globalplan.
RoadGraph`; :func:`junctions_of`), or for a synthetic world from its true road network, generated again from its
manifest (:func:`junctions_of_network`; the campus's OSM ways are offset 0.5–3 m from the true roads by design, as
real OSM is, which is more than the 2 m exit radius): a junction is a node with at least three distinct
neighbours. Its legal exits are the outgoing edges
of the graph (one-ways respected) except the one leading back toward the vehicle (no U-turns), each taken from
``exit_clearance_m`` (8 m) past the node on, so that the junction area, the disk of that radius around the node,
belongs to no exit. An exit's centre line is that of its right-hand lane: the graph edge's line moved
``lane_offset_m`` (1.75 m, half a 3.5 m lane, the route-following baseline's offset) to the right of its direction
of travel; 0 scores against the road's centre line itself.

A sample *approaches* a junction when its exit decision is still open and observable within the horizon:

- the ground-truth future passes through the junction area, within ``pass_radius_m`` (8 m, the exit clearance)
  of the node (6 m excluded every right turn of the fork world's J1, whose ground truth passes 6.1 m from it);
- the vehicle is outside the junction area (at least ``min_approach_m``, 8 m, from the node) and has not begun
  to turn: its heading lies within ``max_heading_deg`` (3°) of the approach road's direction of travel at its
  position (a vehicle already in the turn shows its exit by its pose and its semantic crop: on the fork world
  the turns begin 10–12 m before the node, and 8–10 m out the heading is already 5° (left) to 11° (right) off);
- every legal exit's decision is observable within the horizon, whichever exit the vehicle takes: the distance
  to the node plus ``exit_clearance_m`` + ``decision_margin_m`` (8 + 4 m; the way into an exit along the road's
  L-shaped line, at least the way along any turn) is at most the horizon's path length (the ground truth's arc
  length from the vehicle, H · S on a spatially sampled dataset). This test does not look at which exit the
  ground truth takes: a test on the ground truth's end (does it reach its exit?) would admit tight right turns
  from further out than wide left turns and so bias the sample set, and with it the calibration, toward the
  exits reached by the shorter way;
- the ground truth's last point lies within ``exit_radius_m`` (2 m) of the centre line of one of the legal exits
  (and at least ``decision_margin_m`` along it), the exit it takes.

That exit is the sample's *taken* exit (the drive follows its route, so with the route shown it is the routed
exit).

A mode *takes* exit e when its last point lies within ``exit_radius_m`` of e's centre line (the nearest exit if
several; none otherwise). Per sample, the predicted probability of exit e is the summed p(z|m) of the modes that
take it; the mass of the modes that take no exit (between two exits, off the road, or short of the exits) is
the sample's *no-exit* share, 1 − Σ_e p(e), reported on its own (``no_exit_share``) and counted as an error by
the calibration error (every exit's probability is short by it), never renormalised away.

- ``exit_coverage``: share of the legal exits that at least one mode with p ≥ ``min_prob`` (0.05) takes (mean
  over samples; computed with the route hidden).
- ``routed_exit_rate``: share of samples whose most likely mode takes the taken exit (route shown).
- ``no_exit_share``: mean over samples of the probability of the modes that take no exit.
- ``exit_entropy_nats``: entropy of the predicted exit distribution renormalised over the exits (0 when no
  mode takes an exit).
- ``exit_calibration_error`` (worlds that record true split rates, e.g. the fork world): mean over samples
  and exits of |predicted probability − true rate|.
- ``exit_ece``: expected calibration error of the (sample, exit) probabilities against whether the sample took
  that exit, in ``n_bins`` equal bins (the reliability curve's bins are returned for the figure).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from tridentnet.errors import TridentnetError

EXIT_RADIUS_M = 2.0
EXIT_CLEARANCE_M = 8.0
#: the ground truth passes this close to the node: through the junction area.
PASS_RADIUS_M = EXIT_CLEARANCE_M
#: the vehicle is at least this far from the node (outside the junction area, the disk of the exit clearance).
MIN_APPROACH_M = EXIT_CLEARANCE_M
#: the vehicle's heading lies within this angle of the approach road's direction of travel (not yet turning).
MAX_HEADING_DEG = 3.0
#: the ground truth ends at least this far along its exit's centre line past the line's start (metres).
DECISION_MARGIN_M = 4.0
#: exits are scored against their right-hand lane: the graph's line moved this far right (metres).
LANE_OFFSET_M = 1.75
#: exits whose first direction lies within this angle of the direction back to the vehicle are the way it came.
BACK_ANGLE_DEG = 35.0


@dataclass
class Junction:
    """A junction of the road graph and its outgoing edges.

    Attributes:
        node: graph node index; xy_m: (2,) local metres.
        exits: per outgoing edge, its centre line (M, 2) local metres beyond ``exit_clearance_m``.
        directions: (n_out, 2) unit vectors of each outgoing edge's first few metres.
        labels: a name per outgoing edge (graph edge index, or a world's road name once matched).
        lines: per outgoing edge, the graph's full line (M, 2) local metres from the node (the approach road's
            direction at the vehicle is read from it; empty: the edge's first direction is used).
    """

    node: int
    xy_m: np.ndarray
    exits: list[np.ndarray]
    directions: np.ndarray
    labels: list[str] = field(default_factory=list)
    lines: list[np.ndarray] = field(default_factory=list)


def _cut_from(p: np.ndarray, from_m: float) -> np.ndarray:
    """The part of polyline p (M, 2) beyond arc length ``from_m``, densified to ≤ 1 m steps."""
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= from_m:
        return np.zeros((0, 2))
    grid = np.arange(from_m, s[-1] + 1e-9, 1.0)
    return np.column_stack([np.interp(grid, s, p[:, 0]), np.interp(grid, s, p[:, 1])])


def _direction(p: np.ndarray, over_m: float = 5.0) -> np.ndarray:
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.array([np.interp(min(over_m, s[-1]), s, p[:, 0]), np.interp(min(over_m, s[-1]), s, p[:, 1])])
    d = q - p[0]
    return d / max(float(np.hypot(*d)), 1e-9)


def offset_right(p: np.ndarray, right_m: float) -> np.ndarray:
    """A polyline (M, 2) moved ``right_m`` metres to the right of its direction (normal to its tangent)."""
    if right_m == 0.0 or len(p) < 2:
        return p.copy()
    d = np.gradient(p, axis=0)
    d /= np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)[:, None]
    return p + right_m * np.column_stack([d[:, 1], -d[:, 0]])


def junctions_of(
    graph, exit_clearance_m: float = EXIT_CLEARANCE_M, lane_offset_m: float = LANE_OFFSET_M
) -> list[Junction]:
    """Every node of ``graph`` (a RoadGraph) with ≥ 3 distinct neighbours, with its outgoing edges (their
    right-hand lane centre lines, ``lane_offset_m`` right of the graph's lines, from ``exit_clearance_m`` on)."""
    neighbours: dict[int, set[int]] = {}
    for a, b in zip(graph.edge_from.tolist(), graph.edge_to.tolist(), strict=True):
        neighbours.setdefault(a, set()).add(b)
        neighbours.setdefault(b, set()).add(a)
    out = []
    for node, nb in sorted(neighbours.items()):
        if len(nb) < 3:
            continue
        edges = np.flatnonzero(graph.edge_from == node)
        lines = [graph.edge_points_xy_m(int(e)) for e in edges]
        exits = [offset_right(_cut_from(p, exit_clearance_m), lane_offset_m) for p in lines]
        dirs = np.array([_direction(p) for p in lines])
        labels = [str(int(e)) for e in edges]
        out.append(Junction(node, graph.node_xy_m[node].copy(), exits, dirs, labels, [p.copy() for p in lines]))
    return out


def junctions_of_network(
    network, exit_clearance_m: float = EXIT_CLEARANCE_M, lane_offset_m: float = LANE_OFFSET_M
) -> list[Junction]:
    """The junctions of a synthetic world's true road network (:class:`tridentnet.world.synth.road_network.
    RoadNetwork`): every junction with ≥ 3 distinct neighbours, its outgoing directed edges (one-ways respected)
    with their true right-hand lane centre lines (``lane_offset_m`` > 0; the road's own lane offset, not the
    number) or true centre lines (``lane_offset_m`` 0), from ``exit_clearance_m`` on. Labels are the road's
    name and the exit's compass direction ("Gilman Drive NE"); ``node`` is the network's junction id."""
    edges = network.directed_edges()
    compass = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")
    out = []
    for jn in network.junctions:
        outgoing = [e for e in edges if e.tail == jn.id]
        if len({e.head for e in outgoing} | {e.tail for e in edges if e.head == jn.id}) < 3:
            continue
        lines = [network.edge_centre(e) for e in outgoing]
        lanes = [network.edge_lane(e) if lane_offset_m > 0 else network.edge_centre(e) for e in outgoing]
        exits = [_cut_from(p, exit_clearance_m) for p in lanes]
        dirs = np.array([_direction(p) for p in lines])
        labels = []
        for e, d in zip(outgoing, dirs, strict=True):
            label = f"{network.roads[e.road].name} {compass[int(np.round(np.arctan2(d[1], d[0]) / (np.pi / 4))) % 8]}"
            labels.append(label if label not in labels else f"{label} ({e.id})")
        out.append(Junction(jn.id, np.asarray(jn.xy_m, dtype=np.float64).copy(), exits, dirs, labels, lines))
    return out


def world_from_ego(xy_ego: np.ndarray, pose_xy_m: np.ndarray, yaw_rad: np.ndarray) -> np.ndarray:
    """Ego-frame points (N, ..., 2) → local metres, per sample pose (N, 2) and yaw (N,)."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    shape = (len(c),) + (1,) * (xy_ego.ndim - 2)
    c, s = c.reshape(shape), s.reshape(shape)
    x, y = xy_ego[..., 0], xy_ego[..., 1]
    px, py = pose_xy_m[:, 0].reshape(shape), pose_xy_m[:, 1].reshape(shape)
    return np.stack([px + c * x - s * y, py + s * x + c * y], axis=-1)


@dataclass
class JunctionSamples:
    """The samples that approach a junction.

    Attributes:
        index: (n,) positions in the evaluated arrays.
        junction: (n,) index into the junction list.
        legal: per sample, the indices (into the junction's exits) of its legal exits.
        taken: (n,) the exit the ground truth takes (an index into the junction's exits).
    """

    index: np.ndarray
    junction: np.ndarray
    legal: list[list[int]]
    taken: np.ndarray


def exit_of(point: np.ndarray, junction: Junction, legal: list[int], radius_m: float, margin_m: float = 0.0) -> int:
    """The legal exit whose centre line is nearest to ``point`` within ``radius_m``, else −1; with ``margin_m`` > 0
    the point must also lie at least that far along the line past its start (its nearest line point; the lines
    are sampled every metre), else −1."""
    best, best_d, best_at = -1, radius_m, 0
    for e in legal:
        line = junction.exits[e]
        if len(line) == 0:
            continue
        d_all = np.hypot(*(line - point).T)
        i = int(np.argmin(d_all))
        if float(d_all[i]) <= best_d:
            best, best_d, best_at = e, float(d_all[i]), i
    if best >= 0 and margin_m > 0 and best_at < margin_m:
        return -1
    return best


def _approach_direction(junction: Junction, approach: int, xy_m: np.ndarray) -> np.ndarray:
    """Unit direction of travel toward the node (2,) on the approach edge ``approach`` at the point nearest
    ``xy_m`` (the reverse of the outgoing edge's tangent there)."""
    line = junction.lines[approach] if junction.lines else np.zeros((0, 2))
    if len(line) < 2:
        return -junction.directions[approach]
    i = int(np.argmin(np.hypot(*(line - xy_m).T)))
    a, b = line[max(i - 1, 0)], line[min(i + 1, len(line) - 1)]
    t = b - a
    return -t / max(float(np.hypot(*t)), 1e-9)


def open_approach(
    junction: Junction,
    pose_xy_m: np.ndarray,
    heading: np.ndarray,
    gt_last_xy_m: np.ndarray,
    min_approach_m: float = MIN_APPROACH_M,
    max_heading_deg: float = MAX_HEADING_DEG,
) -> tuple[list[int], int, float] | None:
    """Whether a vehicle at ``pose_xy_m`` (2,) heading along the unit vector ``heading`` (2,), whose ground truth
    ends at ``gt_last_xy_m`` (2,), approaches ``junction`` with its exit decision open (module doc, all but the
    horizon and taken-exit tests): at least ``min_approach_m`` from the node with the node ahead, ≥ 2 legal exits
    (no U-turn), on the approach road within ``max_heading_deg`` of its direction of travel.

    Returns:
        (the legal exits' indices, the index of the outgoing edge back to the vehicle, the distance to the node in
        metres), or None.
    """
    back = junction.xy_m - pose_xy_m
    dist = float(np.hypot(*back))
    if dist < min_approach_m or float(back @ (gt_last_xy_m - pose_xy_m)) <= 0:
        return None  # inside the junction area, or the junction is behind the vehicle
    cosang = junction.directions @ (-back / dist)
    legal = [e for e in range(len(junction.exits)) if cosang[e] < np.cos(np.deg2rad(BACK_ANGLE_DEG))]
    if len(legal) < 2:
        return None
    approach = int(np.argmax(cosang))
    if float(heading @ _approach_direction(junction, approach, pose_xy_m)) < np.cos(np.deg2rad(max_heading_deg)):
        return None  # already turning (or not on the approach road)
    return legal, approach, dist


def find_junction_samples(
    junctions: list[Junction],
    gt_world_xy: np.ndarray,
    pose_xy_m: np.ndarray,
    yaw_rad: np.ndarray | None = None,
    pass_radius_m: float = PASS_RADIUS_M,
    min_approach_m: float = MIN_APPROACH_M,
    exit_radius_m: float = EXIT_RADIUS_M,
    max_heading_deg: float = MAX_HEADING_DEG,
    decision_margin_m: float = DECISION_MARGIN_M,
    exit_clearance_m: float = EXIT_CLEARANCE_M,
) -> JunctionSamples:
    """The samples that approach a junction (module doc): the exit decision still open at the vehicle and taken
    by the ground truth (N, H, 2) local metres within the horizon.

    Args:
        junctions: from :func:`junctions_of`.
        gt_world_xy: (N, H, 2) ground truth in local metres.
        pose_xy_m: (N, 2) the vehicle's position, local metres.
        yaw_rad: (N,) the vehicle's heading (local frame, radians); None: the direction from the vehicle to its
            ground truth's first point.
        pass_radius_m: the ground truth passes this close to the node.
        min_approach_m: the vehicle is at least this far from the node.
        exit_radius_m: the ground truth's last point is this close to an exit's centre line.
        max_heading_deg: the vehicle's heading lies within this angle of the approach road's direction.
        decision_margin_m: the horizon reaches this far along every legal exit's line (module doc).
        exit_clearance_m: where the exits' lines start past the node (as given to :func:`junctions_of`).
    """
    idx, jun, legal_all, taken = [], [], [], []
    if not junctions:
        return JunctionSamples(np.zeros(0, np.int64), np.zeros(0, np.int64), [], np.zeros(0, np.int64))
    tree = cKDTree(np.array([j.xy_m for j in junctions]))
    for i in range(len(gt_world_xy)):
        path = np.vstack([pose_xy_m[i][None], gt_world_xy[i]])
        reach_m = float(np.hypot(*np.diff(path, axis=0).T).sum())
        hits = tree.query_ball_point(path, pass_radius_m)
        cands = sorted({j for h in hits for j in h})
        if yaw_rad is not None:
            heading = np.array([np.cos(yaw_rad[i]), np.sin(yaw_rad[i])])
        else:
            h = gt_world_xy[i, 0] - pose_xy_m[i]
            heading = h / max(float(np.hypot(*h)), 1e-9)
        for j in cands:
            J = junctions[j]
            opened = open_approach(J, pose_xy_m[i], heading, gt_world_xy[i, -1], min_approach_m, max_heading_deg)
            if opened is None:
                continue
            legal, _, dist = opened
            if dist + exit_clearance_m + decision_margin_m > reach_m:
                continue  # the horizon may end before some exit: the decision is not observable
            e = exit_of(gt_world_xy[i, -1], J, legal, exit_radius_m, decision_margin_m)
            if e < 0:
                continue
            idx.append(i)
            jun.append(j)
            legal_all.append(legal)
            taken.append(e)
            break
    return JunctionSamples(np.asarray(idx, np.int64), np.asarray(jun, np.int64), legal_all, np.asarray(taken, np.int64))


def mode_exits(
    junctions: list[Junction], js: JunctionSamples, modes_world_xy: np.ndarray, exit_radius_m: float = EXIT_RADIUS_M
) -> np.ndarray:
    """(n, K) the exit each mode of each junction sample takes (index into its junction's exits), −1 for none.

    Args:
        junctions: from :func:`junctions_of`.
        js: the junction samples.
        modes_world_xy: (n, K, H, 2) the junction samples' modes in local metres.
        exit_radius_m: a mode's last point this close to an exit's centre line takes it.
    """
    n, k = modes_world_xy.shape[:2]
    out = np.full((n, k), -1, np.int64)
    for s in range(n):
        J = junctions[js.junction[s]]
        for m in range(k):
            out[s, m] = exit_of(modes_world_xy[s, m, -1], J, js.legal[s], exit_radius_m)
    return out


def exit_probabilities(exits: np.ndarray, mode_probs: np.ndarray, n_exits: int) -> np.ndarray:
    """(n, n_exits) summed mode probability per exit; ``exits`` (n, K) as from :func:`mode_exits`."""
    out = np.zeros((len(exits), n_exits))
    for e in range(n_exits):
        out[:, e] = np.where(exits == e, mode_probs, 0.0).sum(axis=1)
    return out


def sample_coverage(
    js: JunctionSamples, exits: np.ndarray, mode_probs: np.ndarray, min_prob: float = 0.05
) -> np.ndarray:
    """(n,) per junction sample, the share of its legal exits that some mode with p ≥ min_prob takes; ``exits``
    (n, K) from :func:`mode_exits`, ``mode_probs`` (n, K)."""
    out = np.empty(len(js.index))
    for s in range(len(js.index)):
        reached = {int(e) for e, p in zip(exits[s], mode_probs[s], strict=True) if e >= 0 and p >= min_prob}
        out[s] = len(reached & set(js.legal[s])) / len(js.legal[s])
    return out


def exit_metrics(
    js: JunctionSamples, exits: np.ndarray, mode_probs: np.ndarray, min_prob: float = 0.05
) -> dict[str, float]:
    """``exit_coverage``, ``routed_exit_rate``, ``no_exit_share`` and ``exit_entropy_nats`` (means over the
    junction samples).

    Args:
        js: the junction samples.
        exits: (n, K) from :func:`mode_exits`.
        mode_probs: (n, K) p(z|m) of the same samples.
        min_prob: a mode counts for coverage from this probability on.
    """
    n = len(js.index)
    if n == 0:
        raise TridentnetError("no sample approaches a junction with two or more legal exits")
    width = int(max(max(lg) for lg in js.legal)) + 1
    probs = exit_probabilities(exits, mode_probs, width)
    coverage = sample_coverage(js, exits, mode_probs, min_prob)
    entropy = np.empty(n)
    for s in range(n):
        q = probs[s][probs[s] > 0]
        q = q / q.sum() if q.size else q
        entropy[s] = float(-(q * np.log(q)).sum()) if q.size else 0.0
    top = exits[np.arange(n), np.argmax(mode_probs, axis=1)]
    return {
        "exit_coverage": float(coverage.mean()),
        "routed_exit_rate": float(np.mean(top == js.taken)),
        "no_exit_share": float(np.mean(1.0 - probs.sum(axis=1))),
        "exit_entropy_nats": float(entropy.mean()),
        "n_junction_samples": int(n),
    }


def calibration(
    js: JunctionSamples,
    exits: np.ndarray,
    mode_probs: np.ndarray,
    true_rates: list[dict[int, float] | None],
    n_bins: int = 10,
) -> dict[str, object]:
    """Predicted exit probabilities against the true split rates and the observed exits.

    Args:
        js: the junction samples.
        exits: (n, K) from :func:`mode_exits`.
        mode_probs: (n, K).
        true_rates: per junction (index of the junction list), {exit index: true rate} or None where unknown.
        n_bins: bins of the reliability curve.

    Returns:
        "exit_calibration_error" (mean |p − rate| over the samples at junctions with known rates and their
        exits; None when there are none), "exit_ece", "n_calibration_samples" and "reliability" (per bin:
        mean predicted probability, observed frequency of the exit being taken, count).
    """
    width = int(max(max(lg) for lg in js.legal)) + 1 if len(js.index) else 1
    probs = exit_probabilities(exits, mode_probs, width)
    diffs, pred, hit = [], [], []
    n_cal = 0
    for s in range(len(js.index)):
        rates = true_rates[js.junction[s]]
        for e in js.legal[s]:
            pred.append(probs[s, e])
            hit.append(float(js.taken[s] == e))
        if rates:
            n_cal += 1
            diffs += [abs(probs[s, e] - r) for e, r in rates.items()]
    p, h = np.asarray(pred), np.asarray(hit)
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    b = np.clip(np.digitize(p, edges[1:-1]), 0, n_bins - 1)
    curve, ece = [], 0.0
    for k in range(n_bins):
        m = b == k
        if not m.any():
            continue
        conf, freq = float(p[m].mean()), float(h[m].mean())
        ece += m.sum() / len(p) * abs(conf - freq)
        curve.append(
            {"bin": [float(edges[k]), float(edges[k + 1])], "predicted": conf, "observed": freq, "n": int(m.sum())}
        )
    return {
        "exit_calibration_error": float(np.mean(diffs)) if diffs else None,
        "exit_ece": float(ece) if len(p) else None,
        "n_calibration_samples": n_cal,
        "reliability": curve,
    }


def match_true_rates(
    junctions: list[Junction], splits: list[dict], tol_m: float = 3.0
) -> list[dict[int, float] | None]:
    """Per junction, {exit index: rate} from a world manifest's ``junction_splits`` (the fork world), matched by
    position (within ``tol_m``) and, per exit, by the nearest recorded exit centre line; None where unrecorded.
    Each junction's exit labels become the recorded road names."""
    out: list[dict[int, float] | None] = [None] * len(junctions)
    for rec in splits:
        xy = np.asarray(rec["xy_m"], dtype=np.float64)
        d = [float(np.hypot(*(j.xy_m - xy))) for j in junctions]
        if not d or min(d) > tol_m:
            raise TridentnetError(f"junction {rec.get('junction')} of the world manifest is not in its road graph")
        j = int(np.argmin(d))
        J = junctions[j]
        rates: dict[int, float] = {}
        for ex in rec["exits"]:
            line = np.asarray(ex["centre_xy_m"], dtype=np.float64)
            far = line[np.hypot(*(line - J.xy_m).T) > EXIT_CLEARANCE_M + 5.0]
            dists = [float(np.median(cKDTree(e).query(far)[0])) if len(e) else np.inf for e in J.exits]
            e = int(np.argmin(dists))
            rates[e] = float(ex["rate"])
            J.labels[e] = str(ex["road"])
        out[j] = rates
    return out
