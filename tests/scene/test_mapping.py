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
