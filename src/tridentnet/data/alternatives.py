"""Alternative futures at junctions: the paths a sample would have driven into each other legal exit.

A drive takes one exit at a junction; with the route hidden the model should propose every legal one (issue 13:
``exit_coverage``), but each sample's ground truth shows only the exit taken, and on a world with few drives many
(junction, approach) pairs are driven one way only. For each training sample whose horizon crosses a junction
decision, this module builds the future into every *other* legal exit from the map, and training scores the
decoded modes against them (``loss.alt_wta_weight``) and, where the route is hidden, holds the prior's mass on
the mode nearest each at least at a floor (``loss.alt_prior_weight``, ``loss.alt_prior_floor``).

**Which samples** (the decision still open, as the exit metrics define it, :mod:`tridentnet.evaluation.exits`,
with a looser heading test): the ground truth passes within ``pass_radius_m`` of a junction node, the vehicle is
at least ``min_approach_m`` from it with the node ahead, on the approach road heading within ``max_heading_deg``
of its direction of travel, the junction has ≥ 2 legal exits (no U-turn), and the ground truth's last point lies
within ``exit_radius_m`` of one of them (the taken exit).

**The path into exit e** (local metres, then the dataset's waypoint rule, :func:`~tridentnet.data.waypoints.
select_spaced`): from the vehicle along its own lane of the approach road (the approach line offset by the
vehicle's signed lateral distance from it) to ``turn_start_m`` before the node (of 6, 8, 10 and 12 m, the one
whose path into the taken exit fits the drive best), a cubic Bézier curve through
the junction to the start of exit e's lane (``exit_clearance_m`` past the node) with the two roads' tangents at
its ends and handles 0.4 × the chord (a circular arc's for a right angle is 0.39), then along the exit's lane
(extended straight by ``extend_m`` where the lane ends). The same construction for the taken exit is compared with
the ground truth (ADE, ``taken_fit_m``); samples where it is off by more than ``max_fit_m`` get no alternatives
(a lane change, a road the approach line does not follow).

Stored beside the dataset's manifest as ``alternatives.npz`` (:func:`write_alternatives`), per split:
``<split>_xy_m`` (N, A, H, 2) float32 ego frame (x forward, y left) metres and ``<split>_valid`` (N, A) bool,
A = :data:`MAX_ALTERNATIVES`, with a record of the dataset's content hash (:func:`load_alternatives` checks it),
the world's id, where the junctions came from, the configuration and the counts.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from tridentnet.data.waypoints import DENSIFY_STEP_M, select_spaced
from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.evaluation import exits as ex
from tridentnet.geometry.se2 import Pose2
from tridentnet.io import atomic_write_bytes
from tridentnet.progress import progress as progress_bar

ALTERNATIVES_FILE = "alternatives.npz"
#: Batch keys the training loader adds with ``data.alternatives``: (B, A, H, 2) float32 ego metres, (B, A) bool.
ALT_XY_M, ALT_VALID = "alt_xy_m", "alt_valid"
FORMAT_NAME = "tridentnet-alternatives"
FORMAT_VERSION = 1
#: at most this many alternative exits per sample (a four-way junction has three legal exits: two besides the
#: taken one; five-way ones exist).
MAX_ALTERNATIVES = 3
#: Bézier handle length as a share of the chord.
HANDLE_SHARE = 0.4


@dataclass(frozen=True)
class AlternativesConfig:
    """Which samples get alternative futures and how they are drawn (module doc).

    Attributes:
        pass_radius_m: the ground truth passes this close to the junction node.
        min_approach_m: the vehicle is at least this far from the node.
        max_heading_deg: the vehicle's heading lies within this angle of the approach road's direction of travel.
        exit_radius_m: the ground truth's last point lies this close to the taken exit's lane.
        turn_start_m: where the curve through the junction may start, metres before the node on the vehicle's
            lane: per sample the one whose taken exit fits the drive best, used for its other exits too.
        exit_clearance_m: the exits' lanes start this far past the node (the curve ends there).
        extend_m: an exit's lane is extended straight by this much where it ends.
        max_fit_m: the taken exit's constructed path must lie within this ADE of the ground truth, metres.
    """

    pass_radius_m: float = ex.PASS_RADIUS_M
    min_approach_m: float = ex.MIN_APPROACH_M
    max_heading_deg: float = 10.0
    exit_radius_m: float = ex.EXIT_RADIUS_M
    turn_start_m: tuple[float, ...] = (6.0, 8.0, 10.0, 12.0)
    exit_clearance_m: float = ex.EXIT_CLEARANCE_M
    extend_m: float = 30.0
    max_fit_m: float = 1.5


@dataclass
class Alternatives:
    """Alternative futures of N samples.

    Attributes:
        xy_m: (N, A, H, 2) float32, ego frame (x forward, y left), metres; zeros where not valid.
        valid: (N, A) bool.
        taken_fit_m: (N,) float32 ADE (m) of the taken exit's constructed path against the ground truth (NaN
            where the sample approaches no junction or that path cannot be drawn).
        junction: (N,) int64 index of the junction approached (−1: none).
    """

    xy_m: np.ndarray
    valid: np.ndarray
    taken_fit_m: np.ndarray
    junction: np.ndarray

    def summary(self) -> dict[str, float | int]:
        """Counts and the construction's fit (for the CLI and the file's record)."""
        fit = self.taken_fit_m[np.isfinite(self.taken_fit_m)]
        with_alt = self.valid.any(axis=1)
        return {
            "n_samples": int(len(self.valid)),
            "n_approaching": int(len(fit)),
            "n_with_alternatives": int(with_alt.sum()),
            "n_alternatives": int(self.valid.sum()),
            "taken_fit_median_m": float(np.median(fit)) if len(fit) else float("nan"),
            "taken_fit_p90_m": float(np.percentile(fit, 90)) if len(fit) else float("nan"),
        }


def _densify(p: np.ndarray, step_m: float = DENSIFY_STEP_M) -> np.ndarray:
    """Polyline p (M, 2) resampled every ``step_m`` of arc length (its last point kept)."""
    if len(p) < 2:
        return p.copy()
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    grid = np.append(np.arange(0.0, s[-1], step_m), s[-1])
    return np.column_stack([np.interp(grid, s, p[:, 0]), np.interp(grid, s, p[:, 1])])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.hypot(*v)), 1e-9)


def bezier(a: np.ndarray, tangent_a: np.ndarray, b: np.ndarray, tangent_b: np.ndarray, step_m: float) -> np.ndarray:
    """A cubic Bézier curve (M, 2) from a to b (2,) leaving a along ``tangent_a`` and reaching b along
    ``tangent_b`` (unit vectors), handles :data:`HANDLE_SHARE` × the chord, sampled about every ``step_m``."""
    chord = float(np.hypot(*(b - a)))
    h = HANDLE_SHARE * chord
    c = np.stack([a, a + h * tangent_a, b - h * tangent_b, b])
    n = max(int(np.ceil(1.5 * chord / step_m)), 2)
    t = np.linspace(0.0, 1.0, n)[:, None]
    w = np.hstack([(1 - t) ** 3, 3 * (1 - t) ** 2 * t, 3 * (1 - t) * t**2, t**3])
    return w @ c


def exit_path(
    junction: ex.Junction,
    approach: int,
    exit_index: int,
    pose_xy_m: np.ndarray,
    turn_start_m: float,
    cfg: AlternativesConfig,
) -> np.ndarray | None:
    """The path (M, 2) local metres, ~0.2 m steps, from the vehicle at ``pose_xy_m`` into ``junction``'s exit
    ``exit_index`` (module doc), its curve starting ``turn_start_m`` before the node; ``approach``: the index of
    the outgoing edge that leads back to the vehicle. None where the approach line or the exit lane is too short
    to draw it."""
    line = junction.lines[approach] if junction.lines else np.zeros((0, 2))
    lane = junction.exits[exit_index]
    if len(line) < 2 or len(lane) < 2:
        return None
    toward = _densify(np.asarray(line, dtype=np.float64)[::-1])  # the approach road's line, toward the node
    i = int(np.argmin(np.hypot(*(toward - pose_xy_m).T)))
    t = _unit(toward[min(i + 1, len(toward) - 1)] - toward[max(i - 1, 0)])
    lateral_m = float((pose_xy_m - toward[i]) @ np.array([t[1], -t[0]]))  # right of the direction of travel
    own = ex.offset_right(toward, lateral_m)
    d_node = np.hypot(*(toward - junction.xy_m).T)
    ahead = np.arange(len(own)) >= i
    before_turn = ahead & (d_node >= turn_start_m)
    if not before_turn.any():
        return None
    k = int(np.flatnonzero(before_turn)[-1])
    approach_part = own[i : k + 1]
    if len(approach_part) >= 2:
        t_in = _unit(approach_part[-1] - approach_part[-2])
    else:
        t_in = _unit(own[min(k + 1, len(own) - 1)] - own[max(k - 1, 0)])
    lane = np.asarray(lane, dtype=np.float64)
    t_out = _unit(lane[min(3, len(lane) - 1)] - lane[0])
    t_end = _unit(lane[-1] - lane[max(len(lane) - 4, 0)])
    curve = bezier(approach_part[-1], t_in, lane[0], t_out, DENSIFY_STEP_M)
    tail = np.vstack([lane, lane[-1] + cfg.extend_m * t_end])
    return _densify(np.vstack([pose_xy_m[None], approach_part, curve[1:], tail[1:]]))


def _waypoints_into(
    junction: ex.Junction,
    approach: int,
    exit_index: int,
    ego_from_local: Pose2,
    turn_start_m: float,
    horizon: int,
    spacing_m: float,
    cfg: AlternativesConfig,
) -> np.ndarray | None:
    """(H, 2) ego-frame waypoints (the dataset's spacing rule) of :func:`exit_path` from the vehicle's pose, or
    None where the path cannot be drawn or is too short for H waypoints."""
    path = exit_path(junction, approach, exit_index, ego_from_local.xy, turn_start_m, cfg)
    kept = None if path is None else select_spaced(path, horizon, spacing_m)
    return None if path is None or kept is None else ego_from_local.to_body(path[kept])


def alternative_futures(
    junctions: list[ex.Junction],
    gt_world_xy: np.ndarray,
    pose_xy_m: np.ndarray,
    yaw_rad: np.ndarray,
    spacing_m: float,
    cfg: AlternativesConfig | None = None,
    progress: bool = False,
) -> Alternatives:
    """The alternative futures of N samples (module doc).

    Args:
        junctions: the world's junctions (:func:`tridentnet.evaluation.exit_eval.load_world_junctions`).
        gt_world_xy: (N, H, 2) ground-truth waypoints, local metres.
        pose_xy_m: (N, 2) the vehicle's precise position, local metres.
        yaw_rad: (N,) its heading, radians (local frame).
        spacing_m: S, the dataset's waypoint spacing (metres).
        cfg: which samples and how the paths are drawn (default :class:`AlternativesConfig`).
        progress: show a progress bar.
    """
    cfg = cfg or AlternativesConfig()
    n, horizon = gt_world_xy.shape[:2]
    out_xy = np.zeros((n, MAX_ALTERNATIVES, horizon, 2), np.float32)
    valid = np.zeros((n, MAX_ALTERNATIVES), np.bool_)
    fit = np.full(n, np.nan, np.float32)
    which = np.full(n, -1, np.int64)
    if not junctions or n == 0:
        return Alternatives(out_xy, valid, fit, which)
    tree = cKDTree(np.array([j.xy_m for j in junctions]))
    for i in progress_bar(range(n), desc="alternatives", unit="sample", disable=not progress, leave=False):
        gt_path = np.vstack([pose_xy_m[i][None], gt_world_xy[i]])
        cands = sorted({j for h in tree.query_ball_point(gt_path, cfg.pass_radius_m) for j in h})
        heading = np.array([np.cos(yaw_rad[i]), np.sin(yaw_rad[i])])
        ego_from_local = Pose2(float(pose_xy_m[i, 0]), float(pose_xy_m[i, 1]), float(yaw_rad[i]))
        for j in cands:
            J = junctions[j]
            opened = ex.open_approach(
                J, pose_xy_m[i], heading, gt_world_xy[i, -1], cfg.min_approach_m, cfg.max_heading_deg
            )
            if opened is None:
                continue
            legal, approach, _ = opened
            taken = ex.exit_of(gt_world_xy[i, -1], J, legal, cfg.exit_radius_m)
            if taken < 0:
                continue
            which[i] = j
            gt_ego = ego_from_local.to_body(gt_world_xy[i])

            rule = (horizon, spacing_m, cfg)
            fits = {}
            for ts in cfg.turn_start_m:
                drawn = _waypoints_into(J, approach, taken, ego_from_local, ts, *rule)
                if drawn is not None:
                    fits[ts] = float(np.hypot(*(drawn - gt_ego).T).mean())
            if not fits:
                break
            best_ts = min(fits, key=lambda ts: fits[ts])
            fit[i] = fits[best_ts]
            if fit[i] > cfg.max_fit_m:
                break
            ego = {e: _waypoints_into(J, approach, e, ego_from_local, best_ts, *rule) for e in legal if e != taken}
            ego = {e: p for e, p in ego.items() if p is not None}
            others = [e for e in legal if e in ego][:MAX_ALTERNATIVES]
            for a, e in enumerate(others):
                out_xy[i, a] = ego[e]
                valid[i, a] = True
            break
    return Alternatives(out_xy, valid, fit, which)


def write_alternatives(
    dataset_dir: str | Path,
    world_dir: str | Path,
    cfg: AlternativesConfig | None = None,
    progress: bool = False,
) -> dict[str, dict[str, float | int]]:
    """Compute every split's alternative futures of the dataset at ``dataset_dir`` from the world it was built
    from, and write them atomically to ``dataset_dir/alternatives.npz``.

    Returns:
        per split, :meth:`Alternatives.summary`.

    Raises:
        InputFileError: the world is not the dataset's.
    """
    from tridentnet.data.store import DatasetReader, npz_bytes
    from tridentnet.evaluation.exit_eval import load_world_junctions

    cfg = cfg or AlternativesConfig()
    reader = DatasetReader(dataset_dir)
    world_id = (reader.manifest.get("world") or {}).get("world_id")
    _, _, junctions, _, source = load_world_junctions(world_dir, world_id)
    arrays: dict[str, np.ndarray] = {}
    summaries: dict[str, dict[str, float | int]] = {}
    for name in reader.manifest["splits"]:
        view = reader.split(name)
        pose = np.asarray(view.frames("pose_xy_m"), dtype=np.float64)
        yaw = np.asarray(view.frames("pose_yaw_rad"), dtype=np.float64)
        gt = view.waypoints_all().astype(np.float64)
        alt = alternative_futures(
            junctions, ex.world_from_ego(gt, pose, yaw), pose, yaw, reader.spacing_m, cfg, progress
        )
        arrays[f"{name}_xy_m"] = alt.xy_m
        arrays[f"{name}_valid"] = alt.valid
        summaries[name] = alt.summary()
    record = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "content_sha256": str(reader.manifest.get("content_sha256", "")),
        "world_id": world_id,
        "junction_geometry_source": source,
        "config": asdict(cfg),
        "splits": summaries,
    }
    arrays["record_json"] = np.frombuffer(json.dumps(record).encode("utf-8"), dtype=np.uint8)
    atomic_write_bytes(Path(dataset_dir) / ALTERNATIVES_FILE, npz_bytes(arrays))
    return summaries


def _read_record(z) -> dict:
    """The record of an open ``alternatives.npz`` (np.load's NpzFile)."""
    return json.loads(bytes(z["record_json"]).decode("utf-8"))


def alternatives_current(dataset_dir: str | Path) -> bool:
    """Whether ``dataset_dir/alternatives.npz`` exists and was written for the dataset's current build (its content
    hash)."""
    path = Path(dataset_dir) / ALTERNATIVES_FILE
    manifest = Path(dataset_dir) / "manifest.json"
    if not path.is_file() or not manifest.is_file():
        return False
    try:
        with np.load(path, allow_pickle=False) as z:
            record = _read_record(z)
        content = json.loads(manifest.read_text(encoding="utf-8")).get("content_sha256", "")
    except (OSError, ValueError, KeyError, json.JSONDecodeError):
        return False
    return record.get("format") == FORMAT_NAME and record.get("content_sha256") == str(content)


def load_alternatives(reader, split: str) -> tuple[np.ndarray, np.ndarray]:
    """(xy_m (N, A, H, 2) float32 ego metres, valid (N, A) bool) of ``split`` of the dataset ``reader`` reads.

    Raises:
        TridentnetError: no ``alternatives.npz`` (names the command that writes it).
        InputFileError: the file is not this dataset's (its content hash differs) or lacks the split.
    """
    path = Path(reader.root) / ALTERNATIVES_FILE
    if not path.is_file():
        raise TridentnetError(
            f"{reader.root}: no {ALTERNATIVES_FILE} (data.alternatives needs it; `tridentnet dataset alternatives` "
            "writes it from the world the dataset was built from)"
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            record = _read_record(z)
            if record.get("format") != FORMAT_NAME or int(record.get("version", 0)) > FORMAT_VERSION:
                raise InputFileError(path, f"is not a {FORMAT_NAME} file of version ≤ {FORMAT_VERSION}")
            if record.get("content_sha256") != str(reader.manifest.get("content_sha256", "")):
                raise InputFileError(
                    path, "was written for another build of this dataset (content hash differs): write it again"
                )
            if f"{split}_xy_m" not in z.files:
                raise InputFileError(path, f"has no split {split!r}")
            xy, valid = z[f"{split}_xy_m"], z[f"{split}_valid"]
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
        raise InputFileError(path, f"cannot be read: {exc}") from exc
    if xy.shape[0] != valid.shape[0] or xy.shape[0] != len(reader.split(split)):
        n = len(reader.split(split))
        raise InputFileError(path, f"holds {xy.shape[0]} samples of split {split!r}, the dataset {n}")
    return xy.astype(np.float32, copy=False), valid.astype(np.bool_, copy=False)


def alternatives_figure(reader, split: str, n: int = 8, seed: int = 0) -> np.ndarray:
    """(rows, cols, 3) uint8 RGB: ``n`` samples of ``split`` with alternative futures, drawn at random (``seed``),
    each its semantic crop with the drive's own future (the ground truth's colour) and its alternatives (the modes'
    colour), heading-up."""
    from tridentnet.viz.figures import caption, scene_panel, tile

    xy, valid = load_alternatives(reader, split)
    with_alt = np.flatnonzero(valid.any(axis=1))
    if len(with_alt) == 0:
        raise TridentnetError(f"{reader.root}: no sample of split {split!r} has alternative futures to draw")
    pick = np.sort(np.random.default_rng(seed).choice(with_alt, size=min(n, len(with_alt)), replace=False))
    view = reader.split(split)
    panels = []
    for i in pick:
        sample = view.get([int(i)])
        panel = scene_panel(
            sample["semantic"][0], sample["waypoints"][0], None, xy[i][valid[i]], None, reader.input_spec
        )
        panels.append(caption(panel, f"sample {int(i)}: {int(valid[i].sum())} other exit(s)"))
    return tile(panels, cols=4)
