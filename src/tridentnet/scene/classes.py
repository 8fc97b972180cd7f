"""The semantic classes of tridentnet's maps, their ids and colours.

Colours follow the lab's (AVL, UC San Diego) where it defines them (road, lane marking, crosswalk;
stored by OpenCV as BGR (128, 64, 128), (255, 255, 255), (140, 140, 200)) and Cityscapes otherwise.
"""

from __future__ import annotations

import numpy as np

UNKNOWN = 0
ROAD = 1
LANE_MARKING = 2
CROSSWALK = 3
SIDEWALK = 4
VEGETATION = 5

#: id → name, the class table written into every semantic map's sidecar.
CLASS_NAMES: dict[int, str] = {
    UNKNOWN: "unknown",
    ROAD: "road",
    LANE_MARKING: "lane_marking",
    CROSSWALK: "crosswalk",
    SIDEWALK: "sidewalk",
    VEGETATION: "vegetation",
}
NUM_CLASSES = len(CLASS_NAMES)

#: id → RGB colour of previews.
PALETTE_RGB: dict[int, tuple[int, int, int]] = {
    UNKNOWN: (0, 0, 0),
    ROAD: (128, 64, 128),
    LANE_MARKING: (255, 255, 255),
    CROSSWALK: (200, 140, 140),
    SIDEWALK: (244, 35, 232),
    VEGETATION: (107, 142, 35),
}

#: Classes a vehicle may drive on (road compliance).
DRIVABLE_CLASSES: tuple[int, ...] = (ROAD, LANE_MARKING, CROSSWALK)


def palette_lut_rgb() -> np.ndarray:
    """Lookup table, shape (256, 3) uint8: class id → RGB. Ids outside the table map to black."""
    lut = np.zeros((256, 3), dtype=np.uint8)
    for cid, rgb in PALETTE_RGB.items():
        lut[cid] = rgb
    return lut


def colorize(class_ids: np.ndarray, bgr: bool = False) -> np.ndarray:
    """Class ids (H, W) uint8 → colour image (H, W, 3) uint8, RGB (or BGR for OpenCV writers).

    Fills one channel at a time with ``cv2.LUT``: one (H, W, 3) allocation, no temporary copies (a 10,000 ×
    10,000 px map needs 300 MB for its preview, not three times that).
    """
    import cv2

    lut = palette_lut_rgb()
    order = (2, 1, 0) if bgr else (0, 1, 2)
    img = np.empty((*class_ids.shape, 3), dtype=np.uint8)
    for out_c, src_c in enumerate(order):
        img[..., out_c] = cv2.LUT(class_ids, lut[:, src_c].copy()).reshape(class_ids.shape)
    return img
