"""Compressed image arrays of a dataset shard (``--image-codec zlib``): one zlib stream per sample.

A shard stores its semantic crops and global plans either raw (``semantic.npy`` (n, 400, 400) u8, 160 KB a
sample) or packed, each image array ``<key>`` as two plain ``.npy`` files:

- ``<key>.zlib.npy``: (total,) uint8, the samples' zlib streams (level ``ZLIB_LEVEL``) one after another;
- ``<key>.offsets.npy``: (n + 1,) int64, sample k's stream is ``data[offsets[k]:offsets[k + 1]]``;

with the item shape in the shard's ``shard.json`` (``packed``: key → shape). Class-id crops are long runs of
one value, so a 400 × 400 crop packs into a few KB and decodes in about 0.2 ms (see
``docs/dataset-format.md``, Measured). :class:`PackedImages` reads such an array back with numpy-style
indexing (an int, a slice or an index array), decoding only the samples asked for.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

from tridentnet.errors import InputFileError

ZLIB_LEVEL = 6
IMAGE_KEYS = ("semantic", "plan")
CODECS = ("raw", "zlib")


def packed_files(key: str) -> tuple[str, str]:
    """File names of a packed image array: (streams, offsets)."""
    return f"{key}.zlib.npy", f"{key}.offsets.npy"


def pack_npy_in_place(folder: Path, key: str) -> tuple[int, ...]:
    """Replace ``folder/<key>.npy`` (n, ...) uint8 by its packed files; returns the item shape."""
    src = folder / f"{key}.npy"
    arr = np.load(src, mmap_mode="r", allow_pickle=False)
    streams = [zlib.compress(np.ascontiguousarray(arr[k]).tobytes(), ZLIB_LEVEL) for k in range(len(arr))]
    offsets = np.zeros(len(streams) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([len(s) for s in streams])
    data = np.frombuffer(b"".join(streams), dtype=np.uint8) if streams else np.zeros(0, np.uint8)
    shape = tuple(int(v) for v in arr.shape[1:])
    if arr.dtype != np.uint8:
        raise ValueError(f"{src}: only uint8 image arrays are packed, got {arr.dtype}")
    del arr
    data_name, off_name = packed_files(key)
    np.save(folder / data_name, data, allow_pickle=False)
    np.save(folder / off_name, offsets, allow_pickle=False)
    src.unlink()
    return shape


class PackedImages:
    """A read-only (n, *item_shape) uint8 array over a packed image array of a shard.

    Args:
        folder: the shard folder.
        key: ``"semantic"`` or ``"plan"``.
        item_shape: shape of one image, e.g. (400, 400).
    """

    dtype = np.dtype(np.uint8)

    def __init__(self, folder: Path, key: str, item_shape: tuple[int, ...]) -> None:
        data_name, off_name = packed_files(key)
        self._where = Path(folder) / data_name
        try:
            self._data = np.load(Path(folder) / data_name, mmap_mode="r", allow_pickle=False)
            self._offsets = np.load(Path(folder) / off_name, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputFileError(self._where, f"unreadable packed image array ({exc})") from exc
        self.item_shape = tuple(int(v) for v in item_shape)
        self._item_bytes = int(np.prod(self.item_shape))
        if self._offsets.ndim != 1 or len(self._offsets) < 1 or int(self._offsets[-1]) != len(self._data):
            raise InputFileError(self._where, "offsets do not match the packed data (truncated shard; rebuild)")

    @property
    def shape(self) -> tuple[int, ...]:
        return (len(self._offsets) - 1, *self.item_shape)

    def __len__(self) -> int:
        return len(self._offsets) - 1

    def _decode(self, k: int, out: np.ndarray) -> None:
        a, b = int(self._offsets[k]), int(self._offsets[k + 1])
        try:
            raw = zlib.decompress(self._data[a:b].tobytes())
        except zlib.error as exc:
            raise InputFileError(self._where, f"sample {k} does not decode ({exc}); rebuild the shard") from exc
        if len(raw) != self._item_bytes:
            raise InputFileError(self._where, f"sample {k} decodes to {len(raw)} bytes, expected {self._item_bytes}")
        out[...] = np.frombuffer(raw, dtype=np.uint8).reshape(self.item_shape)

    def __getitem__(self, index) -> np.ndarray:
        n = len(self)
        if isinstance(index, (int, np.integer)):
            k = int(index) + (n if int(index) < 0 else 0)
            if not 0 <= k < n:
                raise IndexError(f"index {index} out of range for {n} samples")
            out = np.empty(self.item_shape, dtype=np.uint8)
            self._decode(k, out)
            return out
        idx = np.arange(n)[index] if isinstance(index, slice) else np.asarray(index, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < -n or idx.max() >= n):
            raise IndexError(f"index out of range for {n} samples")
        idx = np.where(idx < 0, idx + n, idx)
        out = np.empty((len(idx), *self.item_shape), dtype=np.uint8)
        for j, k in enumerate(idx):
            self._decode(int(k), out[j])
        return out

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        arr = self[:]
        return arr if dtype is None else arr.astype(dtype)
