"""Confusion matrices, per-class IoU, mIoU and the run summary.

Definitions: :mod:`autoseg.metrics`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

IGNORE = 255


MISSED = -1
"""Index of the extra column (predicted ``ignore``) in a confusion matrix: ``cm[:, MISSED]``."""


def confusion_matrix(
    pred: np.ndarray, truth: np.ndarray, num_classes: int, ignore: int = IGNORE
) -> np.ndarray:
    """Count ``(truth, prediction)`` pairs over the pixels whose truth is not ``ignore``.

    Args:
        pred: integer ``(H, W)`` predicted ids in ``0..num_classes-1`` or ``ignore``.
        truth: integer ``(H, W)`` ground-truth ids in ``0..num_classes-1`` or ``ignore``.
        num_classes: ``C``, the number of classes of the class set (ids ``0..C-1``).
        ignore: the id that means unknown / ignore (255).

    Returns:
        int64 ``(C, C + 1)``: rows truth, columns prediction, last column predicted ``ignore``.

    Raises:
        ValueError: shapes differ, or an id outside ``0..C-1`` other than ``ignore`` occurs (map
            the labels to the class set first, see :func:`autoseg.classes.map_labels`).
    """
    pred = np.asarray(pred)
    truth = np.asarray(truth)
    if pred.shape != truth.shape:
        raise ValueError(f"prediction {pred.shape} and ground truth {truth.shape} differ in shape")
    if num_classes < 1:
        raise ValueError(f"num_classes must be >= 1, got {num_classes}")
    if not (np.issubdtype(pred.dtype, np.integer) and np.issubdtype(truth.dtype, np.integer)):
        raise ValueError(f"labels must be integer arrays, got {pred.dtype} and {truth.dtype}")
    if pred.dtype == truth.dtype == np.uint8 and num_classes <= ignore <= 255:
        return _confusion_matrix_u8(pred, truth, num_classes, ignore)
    p = pred.ravel().astype(np.int64, copy=False)
    t = truth.ravel().astype(np.int64, copy=False)
    valid = t != ignore
    t = t[valid]
    p = p[valid]
    for what, arr, allow_ignore in (("ground truth", t, False), ("prediction", p, True)):
        bad = (arr < 0) | (arr >= num_classes)
        if allow_ignore:
            bad &= arr != ignore
        if bad.any():
            raise _bad_ids(what, np.unique(arr[bad]).tolist(), num_classes, ignore)
    p = np.where(p == ignore, num_classes, p)  # the MISSED column
    cols = num_classes + 1
    counts = np.bincount(t * cols + p, minlength=num_classes * cols)
    return counts.reshape(num_classes, cols).astype(np.int64, copy=False)


def _bad_ids(what: str, ids: list[int], num_classes: int, ignore: int) -> ValueError:
    return ValueError(
        f"{what} holds ids {ids[:10]} outside 0..{num_classes - 1} (and not {ignore}); map "
        "labels to the evaluated class set with autoseg.classes.map_labels first"
    )


def _confusion_matrix_u8(
    pred: np.ndarray, truth: np.ndarray, num_classes: int, ignore: int
) -> np.ndarray:
    """:func:`confusion_matrix` of uint8 labels: one 256 x 256 count of (truth, prediction).

    Same counts and errors as the general path, without int64 copies and masks of every pixel.
    """
    key = truth.astype(np.uint16) << 8
    key |= pred
    full = np.bincount(key.ravel(), minlength=256 * 256).reshape(256, 256)
    full[ignore] = 0  # truth = ignore: not counted
    present_t = np.flatnonzero(full.sum(axis=1))
    bad_t = [int(v) for v in present_t if v >= num_classes]
    if bad_t:
        raise _bad_ids("ground truth", bad_t, num_classes, ignore)
    present_p = np.flatnonzero(full.sum(axis=0))
    bad_p = [int(v) for v in present_p if v >= num_classes and v != ignore]
    if bad_p:
        raise _bad_ids("prediction", bad_p, num_classes, ignore)
    out = np.empty((num_classes, num_classes + 1), dtype=np.int64)
    out[:, :num_classes] = full[:num_classes, :num_classes]
    out[:, num_classes] = full[:num_classes, ignore]  # the MISSED column
    return out


def _check_cm(cm: np.ndarray) -> np.ndarray:
    cm = np.asarray(cm)
    if cm.ndim != 2 or cm.shape[1] not in (cm.shape[0], cm.shape[0] + 1):
        raise ValueError(
            f"expected a (C, C + 1) confusion matrix (or (C, C) without the missed column), "
            f"got shape {cm.shape}"
        )
    return cm


def iou_per_class(cm: np.ndarray) -> np.ndarray:
    """Per-class IoU of a confusion matrix (see the module docstring for the definition).

    Args:
        cm: ``(C, C + 1)`` from :func:`confusion_matrix` (a ``(C, C)`` matrix is accepted and
            read as having no missed pixels).

    Returns:
        float64 ``(C,)``; NaN for classes absent from both prediction and ground truth.
    """
    cm = _check_cm(cm).astype(np.float64)
    c = cm.shape[0]
    tp = np.diag(cm[:, :c])
    fn = cm.sum(axis=1) - tp
    fp = cm[:, :c].sum(axis=0) - tp
    denom = tp + fp + fn
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denom > 0, tp / np.where(denom > 0, denom, 1.0), np.nan)


def mean_iou(cm: np.ndarray) -> float:
    """mIoU: mean of :func:`iou_per_class` over classes present in prediction or truth.

    Returns:
        The mean as a float; NaN if no class is present (no valid pixel).
    """
    iou = iou_per_class(cm)
    present = ~np.isnan(iou)
    return float(iou[present].mean()) if present.any() else math.nan


@dataclass
class ConfusionAccumulator:
    """A confusion matrix summed over the frames of one trajectory (or any set of frames).

    Attributes:
        num_classes: ``C``, classes ``0..C-1`` of the evaluated class set.
        ignore: the unknown / ignore id (255).
        matrix: the int64 ``(C, C + 1)`` sum so far.
        frames: the number of frames added.
    """

    num_classes: int
    ignore: int = IGNORE
    matrix: np.ndarray = None  # type: ignore[assignment]
    frames: int = 0

    def __post_init__(self) -> None:
        shape = (self.num_classes, self.num_classes + 1)
        if self.matrix is None:
            self.matrix = np.zeros(shape, dtype=np.int64)
        else:
            self.matrix = np.asarray(self.matrix, dtype=np.int64).copy()
            if self.matrix.shape != shape:
                raise ValueError(f"matrix must have shape {shape}, got {self.matrix.shape}")

    def update(self, pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
        """Add one frame; returns that frame's own matrix (for per-frame figures)."""
        cm = confusion_matrix(pred, truth, self.num_classes, self.ignore)
        self.matrix += cm
        self.frames += 1
        return cm

    def add_matrix(self, cm: np.ndarray, frames: int = 1) -> None:
        """Add an already computed ``(C, C + 1)`` matrix (e.g. read back from a cache)."""
        cm = np.asarray(cm, dtype=np.int64)
        if cm.shape != self.matrix.shape:
            raise ValueError(f"matrix must have shape {self.matrix.shape}, got {cm.shape}")
        self.matrix += cm
        self.frames += frames

    def merge(self, other: ConfusionAccumulator) -> None:
        """Add another accumulator of the same class set."""
        self.add_matrix(other.matrix, other.frames)

    def iou_per_class(self) -> np.ndarray:
        """Per-class IoU of the accumulated matrix."""
        return iou_per_class(self.matrix)

    def mean_iou(self) -> float:
        """Return the mIoU of the accumulated matrix."""
        return mean_iou(self.matrix)


def _nan_to_none(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _per_class(iou: np.ndarray, class_names: Sequence[str]) -> dict[str, float | None]:
    return {name: _nan_to_none(v) for name, v in zip(class_names, iou.tolist(), strict=True)}


def summarize(
    per_trajectory: Mapping[str, np.ndarray | ConfusionAccumulator], class_names: Sequence[str]
) -> dict[str, Any]:
    """Summarise per-trajectory confusion matrices as a JSON-serialisable dict (NaN -> None).

    Args:
        per_trajectory: trajectory id -> ``(C, C + 1)`` matrix or :class:`ConfusionAccumulator`.
        class_names: the ``C`` class names, in id order.

    Returns:
        ``{"classes": [...], "dataset_miou", "trajectory_averaged_miou", "iou": {class: IoU}
        (dataset level), "pixels": valid ground-truth pixels, "trajectories": {id: {"miou",
        "iou", "pixels", "frames"}}, "confusion_matrix": summed matrix as nested lists}``;
        ``frames`` is present where accumulators were given.
    """
    names = list(class_names)
    c = len(names)
    if c == 0:
        raise ValueError("class_names is empty")
    total = np.zeros((c, c + 1), dtype=np.int64)
    trajectories: dict[str, Any] = {}
    mious: list[float] = []
    for tid, item in per_trajectory.items():
        frames = item.frames if isinstance(item, ConfusionAccumulator) else None
        cm = item.matrix if isinstance(item, ConfusionAccumulator) else np.asarray(item)
        cm = _check_cm(cm)
        if cm.shape[0] != c:
            raise ValueError(
                f"trajectory {tid!r}: confusion matrix has {cm.shape[0]} classes, "
                f"class_names has {c}"
            )
        if cm.shape[1] == c:
            cm = np.concatenate([cm, np.zeros((c, 1), dtype=cm.dtype)], axis=1)
        total += cm.astype(np.int64)
        miou = mean_iou(cm)
        if math.isfinite(miou):
            mious.append(miou)
        entry: dict[str, Any] = {
            "miou": _nan_to_none(miou),
            "iou": _per_class(iou_per_class(cm), names),
            "pixels": int(cm.sum()),
        }
        if frames is not None:
            entry["frames"] = int(frames)
        trajectories[str(tid)] = entry
    return {
        "classes": names,
        "dataset_miou": _nan_to_none(mean_iou(total)),
        "trajectory_averaged_miou": _nan_to_none(float(np.mean(mious))) if mious else None,
        "iou": _per_class(iou_per_class(total), names),
        "pixels": int(total.sum()),
        "trajectories": trajectories,
        "confusion_matrix": total.tolist(),
    }
