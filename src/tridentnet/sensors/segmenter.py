"""Semantic segmenters: camera image → per-pixel class probabilities over tridentnet's classes.

- :class:`Segmenter` is the interface: ``segment(image) -> (H, W, C) float32`` probabilities, and
  ``label_image(image) -> (H, W) uint8`` the most likely class. ``input_kind`` says what the image is: ``"rgb"``
  (H, W, 3) uint8 for a real network, ``"class_ids"`` (H, W) uint8 — the ground-truth class image a simulated
  camera renders — for the oracle.
- :class:`NoisyOracleSegmenter` turns the true class image into what an imperfect network would output: labels
  bleed across class borders (a Gaussian blur of the one-hot image, ``blur_sigma_px``), then each pixel's label
  is drawn from ``P(observed | true)`` = the confusion matrix's row, with errors in spatially coherent blobs
  (one random draw per ``error_blob_px`` square), as a network's mistakes are.
- :class:`TorchSegmenter` runs any torch module (a ``torch.export`` or TorchScript file, or a module built by the
  caller with its weights from a local state-dict file) — torch is imported only here, and only when it is used.

The class ids are ``tridentnet.scene.classes``; ``UNKNOWN`` (0) means "other" (cars, buildings, sky).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from tridentnet.errors import InputFileError, require_file
from tridentnet.scene.classes import CROSSWALK, LANE_MARKING, NUM_CLASSES, ROAD, SIDEWALK, UNKNOWN, VEGETATION


def segmenter_confusion() -> np.ndarray:
    """The default segmenter's confusion matrix ``P(observed | true)`` (rows true, columns observed), (C, C).

    About a good street-scene network's per-pixel accuracy (road 97 %, vegetation 93 %, sidewalk 90 %, crosswalk
    85 %, lane markings 80 %), and asymmetric as real networks are: thin and rare classes (lane markings,
    crosswalks) are often called road, road is seldom called anything else; sidewalk and vegetation are sometimes
    swapped.
    """
    c = np.zeros((NUM_CLASSES, NUM_CLASSES))
    c[UNKNOWN] = [0.93, 0.03, 0.005, 0.005, 0.02, 0.01]
    c[ROAD] = [0.004, 0.970, 0.010, 0.004, 0.010, 0.002]
    c[LANE_MARKING] = [0.01, 0.17, 0.80, 0.01, 0.01, 0.00]
    c[CROSSWALK] = [0.01, 0.11, 0.02, 0.85, 0.01, 0.00]
    c[SIDEWALK] = [0.01, 0.05, 0.005, 0.005, 0.90, 0.03]
    c[VEGETATION] = [0.02, 0.01, 0.00, 0.00, 0.04, 0.93]
    return c / c.sum(axis=1, keepdims=True)


def street_class_prior() -> np.ndarray:
    """(C,) prior over the true class of a ground cell near a road: other 30 %, road 35 %, lane markings 3 %,
    crosswalks 2 %, sidewalk 12 %, vegetation 18 % (typical street-scene frequencies, not measured on any world)."""
    p = np.zeros(NUM_CLASSES)
    p[[UNKNOWN, ROAD, LANE_MARKING, CROSSWALK, SIDEWALK, VEGETATION]] = [0.30, 0.35, 0.03, 0.02, 0.12, 0.18]
    return p / p.sum()


class Segmenter:
    """The interface. Subclasses implement :meth:`segment`; :meth:`label_image` is its argmax."""

    input_kind: str = "rgb"
    num_classes: int = NUM_CLASSES

    def segment(self, image: np.ndarray) -> npt.NDArray[np.float32]:
        """Image → (H, W, C) float32 class probabilities (each pixel's sum to 1)."""
        raise NotImplementedError

    def label_image(self, image: np.ndarray) -> npt.NDArray[np.uint8]:
        """Image → (H, W) uint8 most likely class."""
        return self.segment(image).argmax(axis=-1).astype(np.uint8)


class NoisyOracleSegmenter(Segmenter):
    """Labels drawn from a confusion matrix around the true class image, with boundary blur.

    Args:
        confusion: (C, C) ``P(observed | true)``, rows sum to 1. Default :func:`segmenter_confusion`.
        blur_sigma_px: standard deviation of the border blur, pixels (0: none).
        error_blob_px: side of the squares that share one random draw, pixels (1: independent pixels).
        seed: seed of the random stream (successive images draw fresh errors).
    """

    input_kind = "class_ids"

    def __init__(
        self,
        confusion: np.ndarray | None = None,
        blur_sigma_px: float = 1.0,
        error_blob_px: int = 8,
        seed: int = 0,
    ) -> None:
        conf = segmenter_confusion() if confusion is None else np.asarray(confusion, dtype=np.float64)
        c = conf.shape[0]
        if conf.shape != (c, c) or np.any(conf < 0) or not np.allclose(conf.sum(axis=1), 1.0, atol=1e-6):
            raise ValueError("confusion must be a (C, C) matrix of P(observed | true) whose rows sum to 1")
        if blur_sigma_px < 0 or error_blob_px < 1:
            raise ValueError("blur_sigma_px must be >= 0 and error_blob_px >= 1")
        self.confusion = conf
        self.num_classes = c
        self.blur_sigma_px = float(blur_sigma_px)
        self.error_blob_px = int(error_blob_px)
        self.rng = np.random.default_rng(seed)

    def observation_probabilities(self, class_ids: np.ndarray) -> npt.NDArray[np.float32]:
        """(H, W, C) P(observed label) per pixel: the blurred one-hot true classes times the confusion matrix
        (the distribution :meth:`label_image` draws from)."""
        ids = self._check(class_ids)
        onehot = np.eye(self.num_classes, dtype=np.float32)[np.minimum(ids, self.num_classes - 1)]
        if self.blur_sigma_px > 0:
            onehot = cv2.GaussianBlur(onehot, (0, 0), self.blur_sigma_px, borderType=cv2.BORDER_REPLICATE)
            if onehot.ndim == 2:
                onehot = onehot[..., None]
        p = onehot @ self.confusion.astype(np.float32)
        return p / p.sum(axis=-1, keepdims=True)

    def _check(self, class_ids: np.ndarray) -> np.ndarray:
        ids = np.asarray(class_ids)
        if ids.ndim != 2 or ids.dtype != np.uint8:
            raise ValueError(f"the oracle reads a (H, W) uint8 class image, got {ids.shape} {ids.dtype}")
        return ids

    def label_pixels(
        self,
        true_class_at: Callable[[npt.NDArray[np.int64]], npt.NDArray[np.uint8]],
        uv_px: npt.NDArray[np.int64],
        image_hw: tuple[int, int],
    ) -> npt.NDArray[np.uint8]:
        """Labels (M,) at integer pixels (M, 2) of one image, asking ``true_class_at(pixels (K, 2))`` for the
        true class only where it is needed (a simulated camera need not render the whole image).

        The border blur is drawn, not computed: each pixel reads the true class at a Gaussian-displaced pixel
        (σ = ``blur_sigma_px``), whose distribution is exactly the blurred one-hot image; the label is then drawn
        from that class's confusion row with one uniform number per ``error_blob_px`` square of this image.
        """
        h, w = image_hw
        uv = np.asarray(uv_px, dtype=np.int64).reshape(-1, 2)
        if self.blur_sigma_px > 0:
            q = np.rint(uv + self.rng.normal(0.0, self.blur_sigma_px, uv.shape)).astype(np.int64)
            q[:, 0] = np.clip(q[:, 0], 0, w - 1)
            q[:, 1] = np.clip(q[:, 1], 0, h - 1)
        else:
            q = uv
        true = np.minimum(true_class_at(q), self.num_classes - 1)
        b = self.error_blob_px
        field = self.rng.random(((h + b - 1) // b, (w + b - 1) // b))
        u = field[uv[:, 1] // b, uv[:, 0] // b]
        cdf = np.cumsum(self.confusion, axis=1)[true]
        return np.minimum((cdf < u[:, None]).sum(axis=1), self.num_classes - 1).astype(np.uint8)

    def label_image(self, image: np.ndarray) -> npt.NDArray[np.uint8]:
        ids = self._check(image)
        h, w = ids.shape
        v, u = np.mgrid[0:h, 0:w]
        uv = np.column_stack([u.reshape(-1), v.reshape(-1)])
        return self.label_pixels(lambda q: ids[q[:, 1], q[:, 0]], uv, (h, w)).reshape(h, w)

    def segment(self, image: np.ndarray) -> npt.NDArray[np.float32]:
        """One-hot (H, W, C) of the drawn labels (the oracle's "network" is certain of its mistakes)."""
        return np.eye(self.num_classes, dtype=np.float32)[self.label_image(image)]


class _Exported:
    """An exported program's module (which refuses ``.eval()``/``.to()``) behind the module interface."""

    def __init__(self, module: Any) -> None:
        self.module = module

    def eval(self) -> _Exported:
        return self

    def to(self, device: str) -> _Exported:
        return self

    def __call__(self, x: Any) -> Any:
        return self.module(x)


class TorchSegmenter(Segmenter):
    """A torch module as segmenter: RGB (H, W, 3) uint8 → logits (1, C, H', W') → softmax, resized to (H, W).

    Args:
        module: a ``torch.nn.Module`` (eval mode is set here).
        mean_rgb, std_rgb: input normalisation, applied to pixels scaled to [0, 1].
        device: where to run it ("cpu" by default).
    """

    input_kind = "rgb"

    def __init__(
        self,
        module: Any,
        mean_rgb: tuple[float, float, float] = (0.485, 0.456, 0.406),
        std_rgb: tuple[float, float, float] = (0.229, 0.224, 0.225),
        device: str = "cpu",
    ) -> None:
        self.module = module.eval().to(device)
        self.mean = np.asarray(mean_rgb, np.float32)
        self.std = np.asarray(std_rgb, np.float32)
        self.device = device

    @classmethod
    def from_file(cls, path: str | Path, **kwargs: Any) -> TorchSegmenter:
        """Load a whole model, weights inside: a ``torch.export`` program (``.pt2``, ``torch.export.save``) or a
        TorchScript module (any other name, ``torch.jit.save``)."""
        import torch

        path = require_file(path, "segmenter model")
        try:
            if path.suffix == ".pt2":
                module = torch.export.load(str(path)).module()
                return cls(_Exported(module), **kwargs)
            module = torch.jit.load(str(path), map_location="cpu")
        except Exception as exc:  # torch raises many types (zip, pickle, runtime) for a file that is not a model
            what = "torch.export program" if path.suffix == ".pt2" else "TorchScript model"
            raise InputFileError(path, f"not a {what} ({str(exc).splitlines()[0] if str(exc) else exc})") from None
        return cls(module, **kwargs)

    @classmethod
    def from_state_dict(cls, module: Any, path: str | Path, **kwargs: Any) -> TorchSegmenter:
        """``module`` (built by the caller) with weights from a local ``torch.save(state_dict)`` file."""
        import torch

        path = require_file(path, "segmenter weights")
        try:
            state = torch.load(str(path), map_location="cpu", weights_only=True)
            module.load_state_dict(state)
        except (RuntimeError, ValueError, KeyError) as exc:
            raise InputFileError(path, f"weights do not fit the segmenter ({str(exc).splitlines()[0]})") from None
        return cls(module, **kwargs)

    def segment(self, image: np.ndarray) -> npt.NDArray[np.float32]:
        import torch

        img = np.asarray(image)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"TorchSegmenter reads (H, W, 3) uint8 RGB, got {img.shape} {img.dtype}")
        x = (img.astype(np.float32) / 255.0 - self.mean) / self.std
        with torch.inference_mode():
            t = torch.from_numpy(np.ascontiguousarray(x.transpose(2, 0, 1)))[None].to(self.device)
            logits = self.module(t)
            if logits.ndim != 4 or logits.shape[0] != 1:
                raise ValueError(f"segmenter output must be (1, C, H, W), got {tuple(logits.shape)}")
            if logits.shape[-2:] != img.shape[:2]:
                logits = torch.nn.functional.interpolate(logits, size=img.shape[:2], mode="bilinear")
            p = torch.softmax(logits[0].float(), dim=0).permute(1, 2, 0).cpu().numpy()
        return p.astype(np.float32)
