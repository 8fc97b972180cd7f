"""Training datasets: ground-truth waypoints, manoeuvre labels, the dataset format and its reader, avl-v1.

See ``docs/dataset-format.md``. Reading::

    from tridentnet.data import DatasetReader
    split = DatasetReader("datasets/h10s3").split("train")
    batch = split.get([0, 1, 2])       # dict of numpy arrays
"""

from tridentnet.data.manoeuvre import MANOEUVRE_NAMES, label_manoeuvre
from tridentnet.data.store import DatasetReader, SplitView
from tridentnet.data.waypoints import DriveFuture, select_spaced, waypoints_ego

__all__ = [
    "MANOEUVRE_NAMES",
    "DatasetReader",
    "DriveFuture",
    "SplitView",
    "label_manoeuvre",
    "select_spaced",
    "waypoints_ego",
]
