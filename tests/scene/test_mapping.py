"""Probabilistic semantic mapping against closed-form posteriors."""

import numpy as np
import pytest

from tridentnet.geometry.se2 import Pose2
from tridentnet.scene.classes import NUM_CLASSES, ROAD, SIDEWALK, UNKNOWN, VEGETATION
from tridentnet.scene.mapping import SemanticMapper, default_confusion


def test_single_cell_posterior_matches_bayes_rule():
    conf = default_confusion(accuracy=0.7)
    mapper = SemanticMapper(0.0, 0.0, 1.0, 1.0, resolution_m_per_px=0.5, confusion=conf)
    labels = np.array([ROAD, ROAD, SIDEWALK, ROAD, VEGETATION])
    assert mapper.integrate(np.tile([[0.5, 0.5]], (len(labels), 1)), labels) == len(labels)
    prior = np.ones(NUM_CLASSES)
    prior[UNKNOWN] = 0.0
    post = prior / prior.sum()
    for o in labels:  # sequential Bayes, by hand
        post = post * conf[:, o]
        post /= post.sum()
    uv = np.rint(mapper.pixel_from_local @ [0.5, 0.5, 1.0]).astype(int)
    np.testing.assert_allclose(mapper.probabilities()[uv[1], uv[0]], post, rtol=1e-9, atol=1e-12)


def test_confusion_corrects_a_biased_segmenter():
    # The segmenter calls sidewalk "road" 40 % of the time, but road is seldom called sidewalk: 4 of 10 "road"
    # labels on a sidewalk cell must still give sidewalk, while a plain majority vote would be fooled at 6/10.
    conf = np.full((NUM_CLASSES, NUM_CLASSES), 0.01)
    conf[ROAD, ROAD] = 0.95
    conf[SIDEWALK, SIDEWALK] = 0.55
    conf[SIDEWALK, ROAD] = 0.40
    conf /= conf.sum(axis=1, keepdims=True)
    mapper = SemanticMapper(0.0, 0.0, 2.0, 2.0, resolution_m_per_px=1.0, confusion=conf)
    lab = np.array([ROAD] * 6 + [SIDEWALK] * 4)
    mapper.integrate(np.tile([[1.0, 1.0]], (10, 1)), lab)
    smap = mapper.to_semantic_map()
    assert smap.lookup(np.array([1.0, 1.0])) == SIDEWALK
    assert smap.lookup(np.array([0.0, 0.0])) == UNKNOWN  # never observed


def test_scan_is_placed_by_pose_and_filtered_by_height():
    mapper = SemanticMapper(-10.0, -10.0, 10.0, 10.0, resolution_m_per_px=0.2)
    pts = np.array([[5.0, 0.0, -1.5], [5.0, 0.0, 2.0]])  # the second is above the ground band
    n = mapper.integrate_scan(pts, np.array([ROAD, VEGETATION]), Pose2(1.0, 2.0, np.pi / 2))
    assert n == 1
    smap = mapper.to_semantic_map()
    assert smap.lookup(np.array([1.0, 7.0])) == ROAD  # 5 m ahead of a north-facing sensor at (1, 2)
    assert (smap.class_ids != UNKNOWN).sum() == 1


def test_bad_input_is_rejected():
    mapper = SemanticMapper(0.0, 0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="labels must be in"):
        mapper.integrate(np.zeros((1, 2)), np.array([NUM_CLASSES]))
    with pytest.raises(ValueError, match="rows sum to 1"):
        SemanticMapper(0.0, 0.0, 1.0, 1.0, confusion=np.ones((3, 3)))


def _street_confusion() -> np.ndarray:
    from tridentnet.sensors.segmenter import segmenter_confusion

    return segmenter_confusion()


def _cell_centres(mapper: SemanticMapper, rows: range, cols: range) -> np.ndarray:
    """Local (x, y) of the centres of the cells rows × cols, (N, 2) metres."""
    v, u = np.meshgrid(np.array(rows), np.array(cols), indexing="ij")
    inv = np.linalg.inv(np.vstack([mapper.pixel_from_local[:2], [0.0, 0.0, 1.0]]))
    uv1 = np.column_stack([u.ravel(), v.ravel(), np.ones(u.size)])
    return (uv1 @ inv.T)[:, :2]


def test_support_rule_rejects_an_isolated_error_blob_and_keeps_a_stripe():
    from tridentnet.scene.classes import CROSSWALK

    conf = _street_confusion()
    mapper = SemanticMapper(0.0, 0.0, 10.0, 10.0, 0.2, confusion=conf, support_px=5, min_support=8)
    road = _cell_centres(mapper, range(5, 45), range(5, 45))
    mapper.integrate(np.repeat(road, 2, axis=0), np.full(2 * len(road), ROAD))
    blob = _cell_centres(mapper, range(10, 11), range(10, 11))  # one cell: 3 wrong labels of one ring
    mapper.integrate(np.repeat(blob, 3, axis=0), np.full(3, CROSSWALK))
    stripe = _cell_centres(mapper, range(30, 33), range(20, 35))  # 0.6 x 3 m, 3 crosswalk labels per cell
    mapper.integrate(np.repeat(stripe, 3, axis=0), np.full(3 * len(stripe), CROSSWALK))
    # Closed form for the blob cell, [2 road, 3 crosswalk]: the per-cell posterior prefers crosswalk.
    log_conf = np.log(np.clip(conf, 1e-12, None))
    lp = np.log(np.ones(NUM_CLASSES) / (NUM_CLASSES - 1)) + 2 * log_conf[:, ROAD] + 3 * log_conf[:, CROSSWALK]
    lp[UNKNOWN] = -np.inf
    assert int(lp.argmax()) == CROSSWALK
    ids, conf_layer = mapper.class_and_confidence()
    assert ids[10, 10] == ROAD  # 3 crosswalk observations within 1 m < 8: no support
    p = np.exp(lp - lp[np.isfinite(lp)].max())
    assert conf_layer[10, 10] == int(np.clip(np.rint(255 * p[ROAD] / p.sum()), 1, 255))
    assert (ids[30:33, 20:35] == CROSSWALK).all()  # every stripe cell has >= 9 x 3 crosswalk labels around it
    mapper.min_support = 0
    assert mapper.to_semantic_map().class_ids[10, 10] == CROSSWALK
    assert mapper.majority_vote_map().class_ids[10, 10] == CROSSWALK
    mapper.min_support = 8
    assert mapper.majority_vote_map().class_ids[10, 10] == ROAD


def test_support_counts_across_tile_borders_match_a_dense_box_sum():
    import cv2

    from tridentnet.scene.mapping import TILE_PX

    rng = np.random.default_rng(3)
    mapper = SemanticMapper(0.0, 0.0, 120.0, 120.0, 0.2, confusion=_street_confusion(), support_px=7, min_support=4)
    pts = rng.uniform([45.0, 45.0], [60.0, 60.0], (20000, 2))  # straddles the tile borders at 51.2 m
    mapper.integrate(pts, rng.integers(0, NUM_CLASSES, len(pts)))
    dense = mapper.counts.astype(np.float64)
    for key in mapper.tiles:
        ty, tx = divmod(key, mapper._tiles_x)
        got = mapper.support(key)
        for c in range(NUM_CLASSES):
            want = cv2.boxFilter(dense[..., c], -1, (7, 7), normalize=False, borderType=cv2.BORDER_CONSTANT)
            v0, u0 = ty * TILE_PX, tx * TILE_PX
            w = want[v0 : v0 + TILE_PX, u0 : u0 + TILE_PX]
            np.testing.assert_array_equal(got[: w.shape[0], : w.shape[1], c], np.rint(w).astype(np.int64))
    with pytest.raises(ValueError, match="odd support_px"):
        SemanticMapper(0.0, 0.0, 1.0, 1.0, support_px=4)
