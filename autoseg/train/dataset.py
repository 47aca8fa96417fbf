"""Training data for torch: a frame as the network sees it, augmentation, a ``Dataset``.

The frames and labels come from :mod:`autoseg.train.splits` (a run's, a manifest's or a
campaign's, split by trajectory; its names are re-exported here).

Frames go through the pipeline's thermal normalisation (:func:`autoseg.thermal.preprocess`:
2-98 percentile rescale, CLAHE, 8 bits), then to ``(x / 255 - MEAN) / STD``. Labels are mapped
to the training class set; 255 (unknown) stays 255 and is ignored by the loss and the metrics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from torch.utils import data as torch_data

from autoseg import classes
from autoseg.train.splits import (
    DEFAULT_RATIOS,
    LABEL_SOURCES,
    SPLITS,
    DatasetError,
    Sample,
    TrainingData,
    assign_splits,
    load_training_data,
)

MEAN = 0.5
"""Input normalisation: ``(thermal8 / 255 - MEAN) / STD`` (CLAHE output is roughly uniform)."""
STD = 0.29


def thermal_input(raw: np.ndarray) -> np.ndarray:
    """A raw frame as the network sees it: :func:`autoseg.thermal.preprocess`, then normalised.

    Returns:
        float32 ``(H, W)``: ``(preprocess(raw) / 255 - MEAN) / STD``.
    """
    from autoseg.thermal import preprocess

    return normalise(preprocess(raw))


def normalise(thermal8: np.ndarray) -> np.ndarray:
    """uint8 preprocessed thermal -> float32 network input ``(x / 255 - MEAN) / STD``."""
    return ((np.asarray(thermal8, dtype=np.float32) / 255.0 - MEAN) / STD).astype(np.float32)


def read_sample(sample: Sample) -> tuple[np.ndarray, np.ndarray]:
    """``(thermal8, labels)``: the preprocessed uint8 frame and the labels in the class set."""
    from autoseg.outputs import read_label_png
    from autoseg.thermal import preprocess, read_frame

    image = preprocess(read_frame(sample.thermal))
    labels = sample.lut[read_label_png(sample.labels)]
    if labels.shape != image.shape:
        raise DatasetError(
            f"labels {sample.labels} are {labels.shape[1]}x{labels.shape[0]}, the frame "
            f"{sample.thermal} {image.shape[1]}x{image.shape[0]}; labels must be in the raw "
            "frame geometry"
        )
    return image, labels


@dataclass(frozen=True)
class Augment:
    """Training augmentation, applied to image and labels alike (labels stay aligned).

    Attributes:
        crop: ``(height, width)`` of the random crop (None: the whole, rescaled frame). A
            rescaled frame smaller than the crop is padded (image 0, labels 255 = ignored).
        scale: the range of the random rescale factor (uniform); ``(1, 1)``: none.
        hflip: flip left-right with probability 1/2.
        vflip: flip top-bottom with probability 1/2 (off by default: oblique frames have sky
            on top).
    """

    crop: tuple[int, int] | None = (256, 256)
    scale: tuple[float, float] = (0.75, 1.25)
    hflip: bool = True
    vflip: bool = False


def augment(
    image: np.ndarray, labels: np.ndarray, rng: np.random.Generator, aug: Augment
) -> tuple[np.ndarray, np.ndarray]:
    """Rescale, crop and flip ``image`` (bilinear) and ``labels`` (nearest) the same way.

    Args:
        image: ``(H, W)`` uint8 or float32.
        labels: ``(H, W)`` uint8 class ids, 255 ignored.
        rng: the random generator (the caller seeds it per sample and epoch).
        aug: what to do.

    Returns:
        ``(image, labels)`` of the crop's size (or the rescaled size without a crop).
    """
    import cv2

    if image.shape != labels.shape:
        raise ValueError(f"image {image.shape} and labels {labels.shape} differ in shape")
    lo, hi = aug.scale
    s = float(rng.uniform(lo, hi)) if hi > lo else float(lo)
    if s != 1.0:
        h, w = image.shape
        size = (max(1, round(w * s)), max(1, round(h * s)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)
        labels = cv2.resize(labels, size, interpolation=cv2.INTER_NEAREST)
    if aug.crop is not None:
        ch, cw = aug.crop
        h, w = image.shape
        if h < ch or w < cw:
            ph, pw = max(0, ch - h), max(0, cw - w)
            image = np.pad(image, ((0, ph), (0, pw)), constant_values=0)
            labels = np.pad(labels, ((0, ph), (0, pw)), constant_values=classes.IGNORE)
            h, w = image.shape
        y = int(rng.integers(0, h - ch + 1))
        x = int(rng.integers(0, w - cw + 1))
        image, labels = image[y : y + ch, x : x + cw], labels[y : y + ch, x : x + cw]
    if aug.hflip and rng.random() < 0.5:
        image, labels = image[:, ::-1], labels[:, ::-1]
    if aug.vflip and rng.random() < 0.5:
        image, labels = image[::-1], labels[::-1]
    return np.ascontiguousarray(image), np.ascontiguousarray(labels)


class SegmentationDataset(torch_data.Dataset[tuple[Any, Any]]):
    """A torch ``Dataset`` of samples: ``(input (1, H, W) float32, labels (H, W) int64)``.

    Frames are read and preprocessed once and kept in memory (uint8). With ``augment`` every
    item draws its rescale, crop and flips from a generator seeded by ``(seed, epoch, index)``
    (:meth:`set_epoch`), so a run is reproducible whatever the loader's workers do.
    """

    def __init__(
        self, samples: Sequence[Sample], augment: Augment | None = None, *, seed: int = 0
    ) -> None:
        self.samples = list(samples)
        self.augment = augment
        self.seed = seed
        self.epoch = 0
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def __len__(self) -> int:
        return len(self.samples)

    def set_epoch(self, epoch: int) -> None:
        """Draw the next epoch's augmentations."""
        self.epoch = epoch

    def frame(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """``(thermal8, labels)`` of sample ``index`` (read once, then from memory)."""
        if index not in self._cache:
            self._cache[index] = read_sample(self.samples[index])
        return self._cache[index]

    def __getitem__(self, index: int) -> tuple[Any, Any]:
        import torch

        image, labels = self.frame(index)
        if self.augment is not None:
            rng = np.random.default_rng((self.seed, self.epoch, index))
            image, labels = augment(image, labels, rng, self.augment)
        x = torch.from_numpy(normalise(image))[None]
        y = torch.from_numpy(labels.astype(np.int64))
        return x, y


__all__ = [
    "Augment",
    "DEFAULT_RATIOS",
    "DatasetError",
    "LABEL_SOURCES",
    "MEAN",
    "SPLITS",
    "STD",
    "Sample",
    "SegmentationDataset",
    "TrainingData",
    "assign_splits",
    "augment",
    "load_training_data",
    "normalise",
    "read_sample",
    "thermal_input",
]
