"""Confidence maps scored: the confidence histogram, coverage curve, kept accuracy, reliability.

Definitions: :mod:`autoseg.metrics`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from autoseg.metrics.confusion import _nan_to_none

CONFIDENCE_LEVELS = 256


def confidence_histogram(
    confidence: np.ndarray, correct: np.ndarray, valid: np.ndarray | None = None
) -> np.ndarray:
    """Count ``(confidence value, right?)`` pairs over the ``valid`` pixels.

    Args:
        confidence: uint8 ``(H, W)`` confidence map.
        correct: bool ``(H, W)``, the label equals the ground truth.
        valid: bool ``(H, W)``, pixels with ground truth (default: all).

    Returns:
        int64 ``(256, 2)``: column 0 wrong, column 1 right.
    """
    confidence = np.asarray(confidence)
    if confidence.dtype != np.uint8:
        raise ValueError(f"confidence must be a uint8 map (0-255), got {confidence.dtype}")
    if confidence.shape != np.shape(correct):
        raise ValueError(f"confidence {confidence.shape} and correct {np.shape(correct)} differ")
    keys = confidence.astype(np.uint16) << 1  # 16-bit keys: no int64 copy of every pixel
    keys |= np.asarray(correct, dtype=bool)
    if valid is not None:
        keys = keys[np.asarray(valid, dtype=bool)]
    counts = np.bincount(keys.ravel(), minlength=2 * CONFIDENCE_LEVELS)
    return counts.reshape(CONFIDENCE_LEVELS, 2).astype(np.int64)


def _check_hist(hist: np.ndarray) -> np.ndarray:
    hist = np.asarray(hist, dtype=np.int64)
    if hist.shape != (CONFIDENCE_LEVELS, 2):
        raise ValueError(f"a confidence histogram is (256, 2), got {hist.shape}")
    return hist


def coverage_curve(hist: np.ndarray) -> dict[str, list[float]]:
    """Coverage and kept accuracy at every confidence threshold, most confident first.

    Returns:
        ``{"threshold": [...], "coverage": [...], "accuracy": [...]}`` (thresholds as
        probabilities; only thresholds that keep at least one more pixel are listed).
    """
    hist = _check_hist(hist)[::-1]
    kept = np.cumsum(hist.sum(axis=1))
    right = np.cumsum(hist[:, 1])
    total = kept[-1]
    levels = np.arange(CONFIDENCE_LEVELS - 1, -1, -1)
    step = hist.sum(axis=1) > 0
    if total == 0:
        return {"threshold": [], "coverage": [], "accuracy": []}
    return {
        "threshold": (levels[step] / 255.0).tolist(),
        "coverage": (kept[step] / total).tolist(),
        "accuracy": (right[step] / kept[step]).tolist(),
    }


def accuracy_at_coverage(hist: np.ndarray, coverage: float) -> float:
    """Kept accuracy when the most confident ``coverage`` share of valid pixels is kept.

    The pixels of the confidence value at which ``coverage`` is reached are taken in proportion.
    NaN without valid pixels.
    """
    if not 0.0 < coverage <= 1.0:
        raise ValueError(f"coverage must lie in (0, 1], got {coverage}")
    hist = _check_hist(hist)[::-1].astype(np.float64)
    n = hist.sum(axis=1)
    total = n.sum()
    if total == 0:
        return math.nan
    want = coverage * total
    before = np.concatenate([[0.0], np.cumsum(n)[:-1]])
    take = np.clip(want - before, 0.0, n)  # pixels taken from each level
    frac = np.divide(take, n, out=np.zeros_like(take), where=n > 0)
    return float((frac * hist[:, 1]).sum() / take.sum())


def reliability(hist: np.ndarray, bins: int = 10) -> dict[str, Any]:
    """Reliability diagram data: per bin of predicted confidence, mean prediction vs accuracy.

    Returns:
        ``{"bins": [{"lo", "hi", "predicted", "observed", "pixels"}], "ece"}``; empty bins are
        left out; ``ece`` is None without valid pixels.
    """
    hist = _check_hist(hist).astype(np.float64)
    p = np.arange(CONFIDENCE_LEVELS) / 255.0
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.minimum(np.searchsorted(edges, p, side="right") - 1, bins - 1)
    out = []
    ece = 0.0
    total = hist.sum()
    for b in range(bins):
        rows = hist[which == b]
        n = rows.sum()
        if n == 0:
            continue
        predicted = float((rows.sum(axis=1) * p[which == b]).sum() / n)
        observed = float(rows[:, 1].sum() / n)
        ece += n / total * abs(predicted - observed)
        out.append(
            {
                "lo": float(edges[b]),
                "hi": float(edges[b + 1]),
                "predicted": predicted,
                "observed": observed,
                "pixels": int(n),
            }
        )
    return {"bins": out, "ece": float(ece) if total else None}


def confidence_summary(
    hist: np.ndarray, coverages: Sequence[float] = (0.5, 0.8, 0.9)
) -> dict[str, Any]:
    """A JSON-serialisable summary of a confidence histogram (curve subsampled to 5 % steps)."""
    hist = _check_hist(hist)
    total = int(hist.sum())
    grid = [round(0.05 * k, 2) for k in range(1, 21)]
    return {
        "pixels": total,
        "accuracy": _nan_to_none(hist[:, 1].sum() / total) if total else None,
        "accuracy_at_coverage": {
            f"{c:.2f}": _nan_to_none(accuracy_at_coverage(hist, c)) for c in coverages
        },
        "coverage_curve": {
            "coverage": grid,
            "accuracy": [_nan_to_none(accuracy_at_coverage(hist, c)) for c in grid],
        },
        "reliability": reliability(hist),
        "histogram": hist.tolist(),
    }
