"""The noisy oracle follows its confusion matrix; a torch module loads from a local file."""

from pathlib import Path

import numpy as np
import pytest

from tridentnet.errors import InputFileError
from tridentnet.scene.classes import CROSSWALK, LANE_MARKING, NUM_CLASSES, ROAD, SIDEWALK
from tridentnet.sensors.segmenter import NoisyOracleSegmenter, TorchSegmenter, segmenter_confusion


def test_oracle_labels_follow_the_confusion_rows():
    conf = segmenter_confusion()
    seg = NoisyOracleSegmenter(conf, blur_sigma_px=0.0, error_blob_px=1, seed=3)
    img = np.full((300, 400), LANE_MARKING, np.uint8)
    img[:150] = CROSSWALK
    labels = seg.label_image(img)
    for cls, rows in ((CROSSWALK, slice(0, 150)), (LANE_MARKING, slice(150, 300))):
        freq = np.bincount(labels[rows].ravel(), minlength=NUM_CLASSES) / labels[rows].size
        np.testing.assert_allclose(freq, conf[cls], atol=0.006)  # 60,000 draws: σ ≤ 0.002


def test_oracle_blur_is_the_blurred_one_hot_and_blobs_share_errors():
    seg = NoisyOracleSegmenter(np.eye(NUM_CLASSES), blur_sigma_px=2.0, error_blob_px=1, seed=0)
    img = np.full((200, 200), ROAD, np.uint8)
    img[:, 100:] = SIDEWALK
    p = seg.observation_probabilities(img)
    draws = np.mean([seg.label_image(img)[:, 98] == SIDEWALK for _ in range(40)])
    assert draws == pytest.approx(p[100, 98, SIDEWALK], abs=0.02)  # 2 px left of the border: about 23 %
    assert seg.label_image(img)[:, 20].tolist() == [ROAD] * 200  # far from the border: exact
    blobs = NoisyOracleSegmenter(segmenter_confusion(), blur_sigma_px=0.0, error_blob_px=10, seed=1)
    lab = blobs.label_image(np.full((100, 100), ROAD, np.uint8)).reshape(10, 10, 10, 10)
    assert (lab == lab[:, :1, :, :1]).all()  # one draw per 10 × 10 square of one class


@pytest.mark.filterwarnings("ignore:`torch.jit.*` is deprecated:DeprecationWarning")
def test_torch_segmenter_from_local_files(tmp_path: Path):
    torch = pytest.importorskip("torch")
    net = torch.nn.Conv2d(3, NUM_CLASSES, 1)
    with torch.no_grad():
        net.weight.zero_()
        net.bias.copy_(torch.arange(NUM_CLASSES, dtype=torch.float32))
    path = tmp_path / "seg.pt"  # TorchScript: a .pt2 torch.export program loads the same way (exporting is slow)
    torch.jit.save(torch.jit.script(net), str(path))
    seg = TorchSegmenter.from_file(path)
    p = seg.segment(np.zeros((8, 12, 3), np.uint8))
    expected = np.exp(np.arange(NUM_CLASSES)) / np.exp(np.arange(NUM_CLASSES)).sum()
    assert p.shape == (8, 12, NUM_CLASSES)
    np.testing.assert_allclose(p[3, 4], expected, rtol=1e-5)
    assert (seg.label_image(np.zeros((8, 12, 3), np.uint8)) == NUM_CLASSES - 1).all()
    # Weights from a state-dict file into a module built by the caller.
    torch.save(net.state_dict(), tmp_path / "w.pt")
    seg2 = TorchSegmenter.from_state_dict(torch.nn.Conv2d(3, NUM_CLASSES, 1), tmp_path / "w.pt")
    np.testing.assert_allclose(seg2.segment(np.zeros((4, 4, 3), np.uint8))[0, 0], expected, rtol=1e-5)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model")
    with pytest.raises(InputFileError, match="not a TorchScript model"):
        TorchSegmenter.from_file(bad)
    with pytest.raises(InputFileError, match="not a torch.export program"):
        TorchSegmenter.from_file(bad.rename(tmp_path / "bad.pt2"))
