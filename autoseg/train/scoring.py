"""Scoring a trained model: whole-frame predictions, confusion matrices per class set, a baseline.

:func:`evaluate` maps predictions and labels to every class set the training set maps to
(:func:`mappable_sets`: ``cm6`` -> cm6, cm5, cm3) and sums their confusion matrices
(:mod:`autoseg.metrics`); :func:`scores` turns them into mIoU and per-class IoU;
:func:`majority_baseline` scores the training labels' most frequent class everywhere. The
training loop (:mod:`autoseg.train.loop`) uses them and re-exports them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from autoseg import classes
from autoseg.metrics import ConfusionAccumulator
from autoseg.train.dataset import SegmentationDataset, normalise
from autoseg.train.model import SegmentationModel, pad_to_stride


def _autocast(device: torch.device, amp: bool) -> Any:
    if amp and device.type == "cuda":
        return torch.autocast("cuda", dtype=torch.bfloat16)
    return torch.autocast(device.type, enabled=False)


@torch.no_grad()
def predict_logits(
    model: SegmentationModel, image8: np.ndarray, device: torch.device, amp: bool = True
) -> torch.Tensor:
    """Class scores ``(C, H, W)`` (float32, on ``device``) of one preprocessed uint8 frame."""
    x = torch.from_numpy(normalise(image8))[None, None].to(device)
    x, (h, w) = pad_to_stride(x)
    with _autocast(device, amp):
        logits = model(x)
    return logits[0, :, :h, :w].float()


def predict_labels(
    model: SegmentationModel, image8: np.ndarray, device: torch.device, amp: bool = True
) -> np.ndarray:
    """uint8 ``(H, W)`` class ids of one preprocessed frame (argmax)."""
    logits = predict_logits(model, image8, device, amp)
    return logits.argmax(0).to(torch.uint8).cpu().numpy()


def evaluate(
    model: SegmentationModel,
    dataset: SegmentationDataset,
    class_set: str,
    device: torch.device,
    *,
    amp: bool = True,
    targets: Sequence[str] | None = None,
) -> dict[str, ConfusionAccumulator]:
    """Confusion matrices of ``model`` on whole frames, per class set in ``targets``.

    ``targets`` defaults to ``class_set`` and every coarser set it maps to (``cm6``: cm6, cm5,
    cm3). Predictions and labels are both mapped with :func:`autoseg.classes.lookup_table`.
    """
    targets = list(targets) if targets is not None else mappable_sets(class_set)
    accs = {t: ConfusionAccumulator(classes.scheme(t).num_classes) for t in targets}
    luts = {t: classes.lookup_table(class_set, t) for t in targets}
    was_training = model.training
    model.eval()
    for i in range(len(dataset)):
        image, labels = dataset.frame(i)
        pred = predict_labels(model, image, device, amp)
        for t, acc in accs.items():
            acc.update(luts[t][pred], luts[t][labels])
    model.train(was_training)
    return accs


def mappable_sets(class_set: str) -> list[str]:
    """``class_set`` and the class sets its labels map to (``cm6`` -> cm6, cm5, cm3)."""
    out = []
    for t in classes.class_sets():
        try:
            classes.lookup_table(class_set, t)
        except KeyError:
            continue
        out.append(t)
    return out


def scores(accs: dict[str, ConfusionAccumulator]) -> dict[str, Any]:
    """``{set: {"miou", "iou": {class: iou}, "frames"}}`` of confusion matrices."""
    out: dict[str, Any] = {}
    for t, acc in accs.items():
        names = classes.scheme(t).names
        iou = acc.iou_per_class()
        out[t] = {
            "miou": acc.mean_iou(),
            "iou": {n: float(v) for n, v in zip(names, iou.tolist(), strict=True)},
            "frames": acc.frames,
        }
    return out


def majority_baseline(
    train: SegmentationDataset, test: SegmentationDataset, class_set: str
) -> dict[str, Any]:
    """Scores of predicting the training labels' most frequent class everywhere on ``test``."""
    counts = np.zeros(256, dtype=np.int64)
    for i in range(len(train)):
        counts += np.bincount(train.frame(i)[1].ravel(), minlength=256)
    counts[classes.IGNORE] = 0
    majority = int(counts.argmax())
    targets = mappable_sets(class_set)
    accs = {t: ConfusionAccumulator(classes.scheme(t).num_classes) for t in targets}
    for i in range(len(test)):
        labels = test.frame(i)[1]
        pred = np.full_like(labels, majority)
        for t, acc in accs.items():
            lut = classes.lookup_table(class_set, t)
            acc.update(lut[pred], lut[labels])
    return {"class": classes.scheme(class_set).name_of(majority), **scores(accs)}
