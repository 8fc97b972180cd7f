"""The model batch and the prediction, named once: keys, shapes, frames and units.

A *sample batch* is what ``SplitView.get`` returns (numpy); the model reads its :data:`MODEL_INPUT_KEYS` as
torch tensors of the same shapes and dtypes (a :class:`ModelBatch`). ``TridentNet.predict`` returns a
:class:`Prediction`; :class:`tridentnet.inference.GenerationResult` and evaluation's arrays use the same names.
The shapes below use B samples, K modes, H waypoints, S / P the semantic / plan sides and R = 2 · n_each route
points (all from :class:`tridentnet.input_spec.InputSpec`). Frames: ego = x forward, y left, origin at the rear
axle, metres; images heading-up, ego at the spec's ego pixel.

This module is a torch-free leaf (TypedDicts over array-likes; it imports nothing from tridentnet).
"""

from __future__ import annotations

from typing import Any, TypedDict

# ---------------------------------------------------------------------------------------------------- batch keys
#: (B, S, S) uint8 class ids (:mod:`tridentnet.scene.classes`), crop at the precise pose.
SEMANTIC = "semantic"
#: (B, P, P) uint8 codes 0 background / 1 road / 2 route, rendered from the GPS pose.
PLAN = "plan"
#: (B, R, 6) float32 structured route points from the GPS pose, columns :data:`ROUTE_POINT_COLUMNS`.
ROUTE_POINTS = "route_points"
#: (B, H, 2) float32 ground-truth waypoints, ego frame metres, from the precise pose.
WAYPOINTS = "waypoints"
#: (B,) uint8 manoeuvre ids (names: :data:`tridentnet.data.manoeuvre.MANOEUVRE_NAMES`).
MANOEUVRE = "manoeuvre"
#: (B,) float32 speed at the sample's frame, m/s.
SPEED_MPS = "speed_mps"
#: (B,) int64 stable sample ids (drive index · 1,000,000 + frame).
SAMPLE_ID = "sample_id"

#: Keys of a sample batch that the model reads (``waypoints`` only in training or for the posterior).
MODEL_INPUT_KEYS: tuple[str, ...] = (SEMANTIC, PLAN, ROUTE_POINTS, WAYPOINTS)
#: Every key of a sample batch, in ``SplitView.get``'s order.
SAMPLE_KEYS: tuple[str, ...] = (*MODEL_INPUT_KEYS, MANOEUVRE, SPEED_MPS, SAMPLE_ID)

#: Columns of the route points: x_m, y_m (ego frame, metres), valid, crossing, signal, stop (0/1 flags).
ROUTE_POINT_COLUMNS: tuple[str, ...] = ("x_m", "y_m", "valid", "crossing", "signal", "stop")
#: Column index of the route points' valid flag.
ROUTE_POINT_VALID = ROUTE_POINT_COLUMNS.index("valid")


class SampleBatch(TypedDict, total=False):
    """A dataset batch (numpy arrays; see the key constants above for each one's shape, frame and unit)."""

    semantic: Any
    plan: Any
    route_points: Any
    waypoints: Any
    manoeuvre: Any
    speed_mps: Any
    sample_id: Any


class ModelBatch(TypedDict, total=False):
    """What the model reads (torch tensors, shapes and dtypes as in :class:`SampleBatch`): ``semantic`` always,
    ``plan`` for the raster plan encoder, ``route_points`` for the route-points encoder, ``waypoints`` for training
    and the posterior."""

    semantic: Any
    plan: Any
    route_points: Any
    waypoints: Any


# ---------------------------------------------------------------------------------------------------- predictions
#: (B, H, 2) waypoints of the most likely mode z* = argmax p(z|m), ego metres.
BEST_XY_M = "best_xy_m"
#: (B, H, 2, 2) their covariances, m².
BEST_COV_M2 = "best_cov_m2"
#: (B,) int64 index of z*.
BEST_MODE = "best_mode"
#: (B, K, H, 2) every mode's waypoints, ego metres.
MODES_XY_M = "modes_xy_m"
#: (B, K, H, 2, 2) every mode's covariances, m².
MODES_COV_M2 = "modes_cov_m2"
#: (B, K) p(z | m), summing to 1.
MODE_PROBS = "mode_probs"
#: (B, K) q(z | m, y) of the recognition model (only with the batch's waypoints, on request; analysis only).
POSTERIOR_PROBS = "posterior_probs"

#: Keys every prediction holds.
PREDICTION_KEYS: tuple[str, ...] = (BEST_XY_M, BEST_COV_M2, BEST_MODE, MODES_XY_M, MODES_COV_M2, MODE_PROBS)


class Prediction(TypedDict, total=False):
    """``TridentNet.predict``'s output (torch tensors; numpy after ``outputs_to_numpy``), keys as above."""

    best_xy_m: Any
    best_cov_m2: Any
    best_mode: Any
    modes_xy_m: Any
    modes_cov_m2: Any
    mode_probs: Any
    posterior_probs: Any
