"""Objectives for tuning the dense CRF: the boundary loss of Bokhovkin et al. and weighted CE.

**Boundary loss** (Bokhovkin, Burnaev, "Boundary Loss for Remote Sensing Imagery Semantic
Segmentation", 2019), computed per class ``c`` on one-hot (or soft) maps ``y`` (reference) and
``p`` (prediction)::

    y_b = maxpool(1 - y, theta0) - (1 - y)         # the class's inner boundary band
    p_b = maxpool(1 - p, theta0) - (1 - p)
    P   = sum(p_b * maxpool(y_b, theta)) / sum(p_b)   # predicted boundary near a true one
    R   = sum(y_b * maxpool(p_b, theta)) / sum(y_b)   # true boundary near a predicted one
    BF1 = 2 P R / (P + R),   loss = mean_c (1 - BF1)

with square max-pool windows of side ``theta0`` (3) and ``theta`` (5), stride 1, and the image
edge not counting as a boundary. Departures from the reference code, stated: a class with no
boundary in either map has an undefined BF1 and is left out of the mean (the reference code
counts it as loss 1); reference pixels equal to ``ignore`` (255) take no part (their boundary
values are zeroed and they do not create boundaries in their neighbours).

**Weighted cross entropy**: ``sum_i w_{y_i} (-log p_{i, y_i}) / sum_i w_{y_i}`` with "balanced"
class weights ``w_c = N / (K n_c)`` (``K`` classes present in the reference, ``n_c`` their pixel
counts), so that rare classes weigh as much as common ones.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter

IGNORE = 255


def _onehot(labels: np.ndarray, num_classes: int) -> np.ndarray:
    out = np.zeros((num_classes, *labels.shape), dtype=np.float32)
    valid = (labels >= 0) & (labels < num_classes)
    idx = np.where(valid, labels, 0).astype(np.intp)
    np.put_along_axis(out, idx[None], valid[None].astype(np.float32), axis=0)
    return out


def _as_maps(pred: np.ndarray, num_classes: int) -> np.ndarray:
    pred = np.asarray(pred)
    if pred.ndim == 2:
        return _onehot(pred.astype(np.int64), num_classes)
    if pred.ndim == 3 and pred.shape[0] == num_classes:
        return pred.astype(np.float32, copy=False)
    raise ValueError(
        f"prediction must be (H, W) class indices or (C={num_classes}, H, W) probabilities; got "
        f"{pred.shape}"
    )


def _pool(x: np.ndarray, size: int) -> np.ndarray:
    # 2-D max-pool per class, stride 1, centred; 'nearest' padding = the edge is no boundary.
    return maximum_filter(x, size=(1, size, size), mode="nearest")


def boundary_f1(
    pred: np.ndarray,
    target: np.ndarray,
    num_classes: int,
    *,
    theta0: int = 3,
    theta: int = 5,
    ignore: int = IGNORE,
) -> np.ndarray:
    """Per-class boundary F1 (``NaN`` for a class with no boundary in either map).

    Args:
        pred: ``(H, W)`` class indices or ``(C, H, W)`` probabilities.
        target: ``(H, W)`` reference class indices ``0..C-1``; ``ignore`` = not evaluated.
        num_classes: ``C``.
        theta0: side of the window that finds boundaries (odd).
        theta: side of the window that tolerates boundary misplacement (odd).
        ignore: reference value excluded from the computation.

    Returns:
        float64 ``(C,)`` boundary F1 per class.
    """
    if theta0 % 2 == 0 or theta % 2 == 0 or theta0 < 3 or theta < 1:
        raise ValueError(f"theta0 (>= 3) and theta must be odd window sides; got {theta0}, {theta}")
    target = np.asarray(target)
    if target.ndim != 2:
        raise ValueError(f"target must be (H, W) class indices; got shape {target.shape}")
    p = _as_maps(pred, num_classes)
    if p.shape[1:] != target.shape:
        raise ValueError(f"prediction {p.shape[1:]} and target {target.shape} differ in shape")
    t = target.astype(np.int64)
    ignored = t == ignore
    bad = ~ignored & ((t < 0) | (t >= num_classes))
    if bad.any():
        raise ValueError(
            f"target holds ids outside 0..{num_classes - 1} (and {ignore}): "
            f"{np.unique(t[bad])[:10].tolist()}"
        )
    y = _onehot(t, num_classes)
    y[:, ignored] = 1.0  # neutral for maxpool(1 - y): ignored pixels create no boundary
    p = p.copy()
    p[:, ignored] = 1.0
    keep = (~ignored)[None].astype(np.float32)
    y_b = (_pool(1.0 - y, theta0) - (1.0 - y)) * keep
    p_b = (_pool(1.0 - p, theta0) - (1.0 - p)) * keep
    y_ext = _pool(y_b, theta)
    p_ext = _pool(p_b, theta)
    sum_p = p_b.sum(axis=(1, 2), dtype=np.float64)
    sum_y = y_b.sum(axis=(1, 2), dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.where(sum_p > 0, (p_b * y_ext).sum(axis=(1, 2), dtype=np.float64) / sum_p, 0)
        recall = np.where(sum_y > 0, (y_b * p_ext).sum(axis=(1, 2), dtype=np.float64) / sum_y, 0)
        f1 = np.where(precision + recall > 0, 2 * precision * recall / (precision + recall), 0.0)
    f1 = np.where((sum_p > 0) | (sum_y > 0), f1, np.nan)
    return f1


def boundary_loss(
    pred: np.ndarray,
    target: np.ndarray,
    num_classes: int,
    *,
    theta0: int = 3,
    theta: int = 5,
    ignore: int = IGNORE,
) -> float:
    """Mean over classes of ``1 - BF1`` (classes without any boundary left out); see module."""
    f1 = boundary_f1(pred, target, num_classes, theta0=theta0, theta=theta, ignore=ignore)
    if np.all(np.isnan(f1)):
        return 0.0  # no boundary anywhere, in either map: nothing misplaced
    return float(np.nanmean(1.0 - f1))


def class_weights(target: np.ndarray, num_classes: int, *, ignore: int = IGNORE) -> np.ndarray:
    """Balanced weights ``N / (K n_c)`` for classes present in ``target`` (0 for absent ones)."""
    t = np.asarray(target).ravel()
    t = t[t != ignore].astype(np.int64)
    counts = np.bincount(t, minlength=num_classes)[:num_classes].astype(np.float64)
    present = counts > 0
    w = np.zeros(num_classes)
    if present.any():
        w[present] = t.size / (present.sum() * counts[present])
    return w


def weighted_cross_entropy(
    probs: np.ndarray,
    target: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    ignore: int = IGNORE,
    eps: float = 1e-7,
) -> float:
    """Class-weighted cross entropy of probabilities ``(C, H, W)`` against ``target`` ``(H, W)``."""
    probs = np.asarray(probs)
    if probs.ndim != 3 or probs.shape[1:] != np.shape(target):
        raise ValueError(
            f"probs must be (C, H, W) on the target's grid {np.shape(target)}; got {probs.shape}"
        )
    c = probs.shape[0]
    w = class_weights(target, c, ignore=ignore) if weights is None else np.asarray(weights, float)
    t = np.asarray(target).ravel().astype(np.int64)
    ok = t != ignore
    if not ok.any():
        raise ValueError("the target has no labelled pixel (all equal ignore)")
    p = probs.reshape(c, -1)[:, ok]
    tt = t[ok]
    pt = np.take_along_axis(p, tt[None], axis=0)[0].astype(np.float64)
    wt = w[tt]
    return float(np.sum(wt * -np.log(np.clip(pt, 0, 1) + eps)) / np.sum(wt))


def mean_iou(
    pred: np.ndarray, target: np.ndarray, num_classes: int, *, ignore: int = IGNORE
) -> float:
    """MIoU over classes present in prediction or reference (absent classes left out)."""
    p = np.asarray(pred).ravel().astype(np.int64)
    t = np.asarray(target).ravel().astype(np.int64)
    ok = (t != ignore) & (p >= 0) & (p < num_classes)
    cm = np.bincount(t[ok] * num_classes + p[ok], minlength=num_classes**2).reshape(
        num_classes, num_classes
    )
    inter = np.diag(cm).astype(np.float64)
    union = cm.sum(0) + cm.sum(1) - np.diag(cm)
    present = union > 0
    return float(np.mean(inter[present] / union[present])) if present.any() else float("nan")
