"""Encoders of TridentNet: class-fraction inputs, the conv image encoder, the route points MLP, the BiLSTM.

Images arrive as class ids (uint8, heading-up, rows growing down). :class:`ClassFractions` turns them into
one channel per class holding the fraction of that class in each ``factor × factor`` block (area averaging of
the one-hot image): a thin lane marking survives as a fraction instead of vanishing as in nearest resizing.
"""

from __future__ import annotations

import torch
from torch import nn

from tridentnet.model.config import conv_output_px


class ClassFractions(nn.Module):
    """Class ids (B, S, S) uint8 → class fractions (B, C, S/f, S/f) float32, channels_last memory format.

    For an even ``factor`` the image is read as uint16 pairs of pixels; a 65,536-entry table maps each pair
    to its per-class counts packed in the bits of an int32 (``index_select`` with int32 indices), the packed
    counts of a ``factor × factor`` block are summed (its rows, then the pairs of each row), then unpacked
    straight into channels_last order. That is ~6× faster than comparing against every class on a
    2-core CPU. Other factors (and ``factor == 1``) compare against each class.

    Args:
        num_classes: ids 0 … num_classes − 1; larger ids count as no class.
        factor: block side in pixels.
        drop_background: leave out class 0 (its fraction is implied).
    """

    pair_lut: torch.Tensor  # (65536,) int32 packed counts per uint16 pixel pair (buffer, packed mode only)
    shifts: torch.Tensor  # (1, C, 1, 1) int32 bit offsets of the classes (buffer, packed mode only)

    def __init__(self, num_classes: int, factor: int, drop_background: bool) -> None:
        super().__init__()
        self.num_classes = num_classes
        self.factor = factor
        self.first_class = 1 if drop_background else 0
        self.channels = num_classes - self.first_class
        bits = (factor * factor).bit_length()
        self.bits = bits
        self.packed = factor % 2 == 0 and self.channels * bits <= 31
        classes = torch.arange(self.first_class, num_classes, dtype=torch.uint8)
        self.register_buffer("classes", classes.view(1, -1, 1, 1), persistent=False)
        if self.packed:
            v = torch.arange(65536, dtype=torch.int64)
            lo, hi = v & 255, v >> 8  # the two pixels of a little-endian uint16 pair
            lut = torch.zeros(65536, dtype=torch.int64)
            for i, c in enumerate(range(self.first_class, num_classes)):
                lut += ((lo == c).long() + (hi == c).long()) << (bits * i)
            self.register_buffer("pair_lut", lut.to(torch.int32), persistent=False)
            shifts = torch.arange(self.channels, dtype=torch.int32) * bits
            self.register_buffer("shifts", shifts.view(1, -1, 1, 1), persistent=False)

    def forward(self, ids: torch.Tensor) -> torch.Tensor:
        B, S, _ = ids.shape
        f = self.factor
        n = S // f
        if self.packed and ids.device.type == "cpu" and ids.dtype == torch.uint8:
            pairs = ids.contiguous().view(torch.uint16).view(-1).int()  # (B·S·S/2,) int32 indices
            packed = torch.index_select(self.pair_lut, 0, pairs).view(B, n, f, n * (f // 2))
            # the f rows of each block first (contiguous runs), then the f/2 pairs of each row
            packed = packed.sum(2, dtype=torch.int32).view(B, n, n, f // 2).sum(3, dtype=torch.int32)
            counts = (packed.unsqueeze(-1) >> self.shifts.view(-1)).bitwise_and_((1 << self.bits) - 1)
            # (B, n, n, C) is already the channels_last order of (B, C, n, n)
            out = counts.permute(0, 3, 1, 2).float().mul_(1.0 / (f * f))
        else:
            onehot = (ids.unsqueeze(1) == self.classes.to(ids.dtype)).float()
            out = nn.functional.avg_pool2d(onehot, f) if f > 1 else onehot
        return out.contiguous(memory_format=torch.channels_last)


class ConvEncoder(nn.Module):
    """The reference image encoder: unpadded stride-2 convs with LeakyReLU, flatten, FC, LeakyReLU.

    Input (B, C, S, S) float (channels_last is fastest on CPU); output (B, feature_dim).
    """

    def __init__(
        self,
        in_channels: int,
        input_px: int,
        channels: tuple[int, ...],
        kernels: tuple[int, ...],
        stride: int,
        feature_dim: int,
    ) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in = in_channels
        for c_out, k in zip(channels, kernels, strict=True):
            layers += [nn.Conv2d(c_in, c_out, k, stride=stride), nn.LeakyReLU(0.01)]
            c_in = c_out
        self.convs = nn.Sequential(*layers)
        side = conv_output_px(input_px, kernels, stride)
        self.flat_dim = c_in * side * side
        self.fc = nn.Linear(self.flat_dim, feature_dim)
        self.act = nn.LeakyReLU(0.01)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.fc(self.convs(x).flatten(1)))


class RoutePointsEncoder(nn.Module):
    """Structured route points (B, R, 6) [x_m, y_m, valid, crossing, signal, stop] → (B, feature_dim).

    Positions are scaled by 1/20 m so that the inputs are of order one; invalid rows are zeroed.
    """

    def __init__(self, rows: int, hidden: int, feature_dim: int) -> None:
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(rows * 6, hidden), nn.LeakyReLU(0.01), nn.Linear(hidden, feature_dim), nn.LeakyReLU(0.01)
        )

    def forward(self, route_points: torch.Tensor) -> torch.Tensor:
        valid = route_points[..., 2:3]
        xy = route_points[..., :2] * (1.0 / 20.0)
        x = torch.cat([xy * valid, route_points[..., 2:]], dim=-1)
        return self.mlp(x.flatten(1))


class FutureEncoder(nn.Module):
    """Recognition-model encoder: BiLSTM over the H future positions (B, H, 2) ego metres → (B, 4·hidden).

    The final (h, c) of both directions, concatenated. Positions are scaled by 1/10 m.
    """

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.lstm = nn.LSTM(2, hidden, batch_first=True, bidirectional=True)
        self.out_dim = 4 * hidden

    def forward(self, xy_ego_m: torch.Tensor) -> torch.Tensor:
        _, (h, c) = self.lstm(xy_ego_m * 0.1)
        return torch.cat([h[0], h[1], c[0], c[1]], dim=-1)
