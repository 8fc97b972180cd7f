"""Recovery samples: training frames rendered at a pose pushed off the logged path, with waypoints that return.

A model trained only on logged poses never sees the vehicle off its lane, so in closed loop a small drift is
never corrected (the covariate shift of behaviour cloning; ChauffeurNet's remedy is to perturb the trajectory).
A share ``fraction`` of a training drive's samples is rendered at the logged pose moved sideways by ``d`` and
turned by ``dψ`` (both uniform, seeded per drive); their waypoints follow the logged path shifted by the same
``d``, the shift fading linearly to zero ``merge_m`` metres along it, so the target steers back onto the path:

    path_shifted(s) = path(s) + d · n₀ · max(0, 1 − s / merge_m)

(``n₀`` the left normal at the logged pose, ``s`` the arc length from it), taken by the same waypoint rule
(:func:`tridentnet.data.waypoints.select_spaced`) from the shifted pose and expressed in the perturbed ego frame.
Only training drives are perturbed: test samples stay the logged ones, so open-loop figures are comparable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tridentnet.data.waypoints import DriveFuture, select_spaced
from tridentnet.geometry.se2 import Pose2


@dataclass(frozen=True)
class Perturbed:
    """The perturbed samples of one drive (index k into the drive's samples).

    Attributes:
        mask: (n,) bool, which samples are perturbed.
        lateral_m: (n,) sideways shift of the pose, metres (left positive; 0 where not perturbed).
        yaw_rad: (n,) added heading, radians.
        pose_xy_m: (n, 2) the rendered pose, local metres (the logged one where not perturbed).
        pose_yaw_rad: (n,) its heading, radians.
        waypoints_ego_m: (n, H, 2) the targets in the rendered pose's ego frame (x forward, y left), metres.
    """

    mask: np.ndarray
    lateral_m: np.ndarray
    yaw_rad: np.ndarray
    pose_xy_m: np.ndarray
    pose_yaw_rad: np.ndarray
    waypoints_ego_m: np.ndarray


def perturb_drive_samples(
    xy_local_m: np.ndarray,
    yaw_rad: np.ndarray,
    frames: np.ndarray,
    waypoints_ego_m: np.ndarray,
    *,
    fraction: float,
    lateral_m: float,
    yaw_max_rad: float,
    merge_m: float,
    seed: tuple[int, int],
    densify_step_m: float,
    lookahead_m: float,
    spacing_m: float,
) -> Perturbed:
    """Perturb a share of one drive's samples (see the module doc).

    Args:
        xy_local_m: (T, 2) the drive's logged rear-axle positions, local metres.
        yaw_rad: (T,) its headings, radians.
        frames: (n,) the samples' frame indices.
        waypoints_ego_m: (n, H, 2) their logged targets (kept where a sample is not perturbed).
        fraction: share of samples to perturb, in [0, 1].
        lateral_m: shifts are uniform in [−lateral_m, lateral_m], metres.
        yaw_max_rad: heading changes are uniform in [−yaw_max_rad, yaw_max_rad].
        merge_m: the shift fades to zero over this arc length, metres.
        seed: (build seed, drive index): the draws depend on nothing else.
        densify_step_m: the waypoint rule's densification step, metres (the build's).
        lookahead_m: the rule's look-ahead, metres.
        spacing_m: S, metres.

    Returns:
        :class:`Perturbed`. A sample whose shifted path yields fewer than H waypoints is left as logged.
    """
    n, horizon = len(frames), waypoints_ego_m.shape[1]
    rng = np.random.default_rng(list(seed))
    chosen = rng.random(n) < fraction
    d_all = rng.uniform(-lateral_m, lateral_m, n)
    psi_all = rng.uniform(-yaw_max_rad, yaw_max_rad, n)
    xy_f = np.asarray(xy_local_m, dtype=np.float64)[frames]
    yaw_f = np.asarray(yaw_rad, dtype=np.float64)[frames]
    out_xy, out_yaw = xy_f.copy(), yaw_f.copy()
    wps = np.array(waypoints_ego_m, dtype=np.float32, copy=True)
    lat, dyaw = np.zeros(n), np.zeros(n)
    if not chosen.any():
        return Perturbed(chosen, lat, dyaw, out_xy, out_yaw, wps)
    future = DriveFuture(xy_local_m, yaw_rad, densify_step_m, lookahead_m)
    for k in np.flatnonzero(chosen):
        i = int(frames[k])
        s_rel, path_xy, _ = future.densified(i)
        yaw_i = float(future.yaw_unwrapped_rad[i])
        normal = np.array([-np.sin(yaw_i), np.cos(yaw_i)])
        shifted = path_xy + d_all[k] * normal * np.clip(1.0 - s_rel / merge_m, 0.0, 1.0)[:, None]
        kept = select_spaced(shifted, horizon, spacing_m)
        if kept is None:
            chosen[k] = False
            continue
        pose = Pose2(float(shifted[0, 0]), float(shifted[0, 1]), yaw_i + float(psi_all[k]))
        wps[k] = pose.to_body(shifted[kept])
        out_xy[k] = shifted[0]
        out_yaw[k] = yaw_f[k] + psi_all[k]
        lat[k], dyaw[k] = d_all[k], psi_all[k]
    return Perturbed(chosen, lat, dyaw, out_xy, out_yaw, wps)
