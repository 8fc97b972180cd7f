"""ClassFractions: the packed-bits area averaging equals one-hot + average pooling, and a hand case."""

from __future__ import annotations

import pytest
import torch

from tridentnet.model.encoders import ClassFractions, ConvEncoder


@pytest.mark.parametrize(
    ("num_classes", "size", "factor", "drop"),
    [(6, 400, 4, True), (6, 400, 4, False), (3, 200, 2, True), (3, 200, 2, False), (6, 400, 2, True)],
)
def test_packed_fractions_equal_onehot_average(num_classes, size, factor, drop):
    g = torch.Generator().manual_seed(0)
    ids = torch.randint(0, num_classes, (2, size, size), generator=g, dtype=torch.uint8)
    frac = ClassFractions(num_classes, factor, drop)
    assert frac.packed
    first = 1 if drop else 0
    onehot = torch.stack([(ids == c).float() for c in range(first, num_classes)], 1)
    expected = torch.nn.functional.avg_pool2d(onehot, factor)
    got = frac(ids)
    assert got.shape == (2, num_classes - first, size // factor, size // factor)
    torch.testing.assert_close(got, expected, rtol=0, atol=0)


def test_fraction_hand_case_thin_marking_survives():
    ids = torch.zeros(1, 8, 8, dtype=torch.uint8)
    ids[0, 0:4, 1] = 2  # a one-pixel-wide lane marking through the top-left 4x4 block
    ids[0, 4:8, 4:8] = 1  # road filling the bottom-right block
    ids[0, 7, 7] = 9  # an id outside the table counts as no class
    out = ClassFractions(6, 4, drop_background=True)(ids)
    assert out.shape == (1, 5, 2, 2)
    assert out[0, 1, 0, 0].item() == pytest.approx(4 / 16)  # class 2 channel (index 1)
    assert out[0, 0, 1, 1].item() == pytest.approx(15 / 16)  # class 1 channel
    assert out[0, :, 0, 1].sum().item() == 0.0
    odd = ClassFractions(6, 1, drop_background=True)  # the comparison path
    assert not odd.packed
    assert odd(ids)[0, 1].sum().item() == 4.0


@pytest.mark.parametrize(("px", "flat"), [(100, 64 * 4 * 4), (200, 7744)])
def test_conv_encoder_flat_sizes_match_reference(px, flat):
    enc = ConvEncoder(5, px, (32, 48, 64, 64), (7, 5, 3, 3), 2, 16)
    assert enc.flat_dim == flat
    assert enc(torch.zeros(2, 5, px, px)).shape == (2, 16)
