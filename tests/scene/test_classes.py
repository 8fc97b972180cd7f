"""The class table and its colours."""

import numpy as np

from tridentnet.scene.classes import CLASS_NAMES, PALETTE_RGB, colorize


def test_colorize_matches_palette_in_rgb_and_bgr():
    ids = np.random.default_rng(0).integers(0, len(CLASS_NAMES), (37, 53)).astype(np.uint8)
    rgb, bgr = colorize(ids), colorize(ids, bgr=True)
    assert rgb.shape == (37, 53, 3) and rgb.dtype == np.uint8
    for cid, colour in PALETTE_RGB.items():
        mask = ids == cid
        assert (rgb[mask] == colour).all()
        assert (bgr[mask] == colour[::-1]).all()


def test_lab_colours():
    # The lab's colours as OpenCV stores them (BGR): road (128, 64, 128), crosswalk (140, 140, 200).
    assert PALETTE_RGB[CLASS_NAMES_INV["road"]][::-1] == (128, 64, 128)
    assert PALETTE_RGB[CLASS_NAMES_INV["crosswalk"]][::-1] == (140, 140, 200)
    assert PALETTE_RGB[CLASS_NAMES_INV["lane_marking"]] == (255, 255, 255)


CLASS_NAMES_INV = {v: k for k, v in CLASS_NAMES.items()}
