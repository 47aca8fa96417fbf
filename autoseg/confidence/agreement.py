"""Thermal agreement: how typical a pixel's thermal value is of its label's class in its frame.

Two kinds of evidence, both from the raw frame and the frame's own labels (no training data):
:func:`thermal_agreement` compares the pixel with the class-conditional histograms of the whole
frame; :func:`local_thermal_contrast` with the mean and spread of its label's pixels around it
(a roof the 10 m land cover calls grass stands out of the lawn around it even where the frame's
grass histogram is broad).
"""

from __future__ import annotations

import numpy as np

from autoseg.confidence.geometry import UNKNOWN

THERMAL_BINS = 64
"""Bins of the per-frame class-conditional thermal histograms (:func:`thermal_agreement`)."""

_POSTERIOR_FLOOR = 1e-4  # log posterior >= -9.2
_MARGIN_CLIP = 8.0  # the log-likelihood margin is clipped to +-8 nats, then scaled by 1/4
_MARGIN_ALONE = 5.0  # margin of a class with no other class in the frame


def thermal_agreement(
    thermal: np.ndarray, labels: np.ndarray, unknown: int = UNKNOWN
) -> tuple[np.ndarray, np.ndarray]:
    """How typical each pixel's thermal value is of its label's class, from the frame's own labels.

    The labelled pixels' values are binned (:data:`THERMAL_BINS` bins between the 0.5th and 99.5th
    percentile); per class, the histogram of its pixels (smoothed by a Gaussian of one bin) gives
    ``n_c p(t | c)``. All table work is on a ``(256, bins)`` array; each pixel then reads two
    entries (no per-pixel loop).

    Args:
        thermal: the raw ``(H, W)`` frame (any real dtype; counts or kelvin: only the order and
            the spacing of values within the frame matter).
        labels: uint8 ``(H, W)`` class ids, ``unknown`` where there is no label.
        unknown: the id without a label.

    Returns:
        ``(log_posterior, margin)``, float32 ``(H, W)``: ``log P(c | bin)`` of the label's class
        ``c`` among the frame's classes (floored at log 1e-4), and ``(log p(t | c) - max over the
        frame's other classes c' of log p(t | c'))``, clipped to +-8 and divided by 4 (5/4 where
        the frame has one class). Both are 0 where ``labels`` is unknown.

    Raises:
        ValueError: ``thermal`` and ``labels`` differ in shape.
    """
    from scipy.ndimage import gaussian_filter1d

    t = np.asarray(thermal, dtype=np.float32)
    labels = np.asarray(labels)
    if t.shape != labels.shape:
        raise ValueError(f"thermal frame {t.shape} and labels {labels.shape} differ in shape")
    valid = labels != unknown
    zero = np.zeros(labels.shape, np.float32)
    if not valid.any():
        return zero, zero.copy()
    sample = t[valid][::7]
    lo, hi = np.percentile(sample, (0.5, 99.5))
    scale = THERMAL_BINS / max(float(hi - lo), 1e-6)
    b = np.clip(((t - lo) * scale).astype(np.int32), 0, THERMAL_BINS - 1)
    key = labels.astype(np.int32) * THERMAL_BINS + b
    h = np.bincount(key[valid], minlength=256 * THERMAL_BINS).astype(np.float64)
    h = gaussian_filter1d(h.reshape(256, THERMAL_BINS), 1.0, axis=1, mode="nearest")
    n = h.sum(axis=1)
    present = n > 0
    present[unknown] = False
    # posterior of each class per bin among the frame's classes (its frequency included)
    joint = np.where(present[:, None], h + 1e-3, 0.0)
    post = joint / joint.sum(axis=0, keepdims=True)
    log_post = np.log(np.clip(post, _POSTERIOR_FLOOR, 1.0))
    # likelihood margin over the best other class
    like = (h + 0.5 / THERMAL_BINS) / (n[:, None] + 0.5)
    ll = np.where(present[:, None], np.log(like), -np.inf)
    top2 = np.sort(ll, axis=0)[-2:]  # second best, best per bin
    if present.sum() < 2:
        margin = np.full(ll.shape, _MARGIN_ALONE)
    else:
        other = np.where(ll >= top2[1], top2[0], top2[1])
        margin = np.clip(ll - other, -_MARGIN_CLIP, _MARGIN_CLIP)
    margin = np.where(present[:, None], margin, 0.0) / 4.0
    lp = np.where(valid, log_post.ravel()[key], 0.0).astype(np.float32)
    mg = np.where(valid, margin.ravel()[key], 0.0).astype(np.float32)
    return lp, mg


CONTRAST_WINDOWS = (31, 63)
"""Windows (pixels, square) of :func:`local_thermal_contrast`: a building or a road of a few tens
of pixels in a 640 x 512 frame, and the block around it."""

CONTRAST_POOL = 4
"""The local statistics are computed on a grid of ``CONTRAST_POOL`` x ``CONTRAST_POOL`` blocks and
read back at each pixel's block (the windows are 8-16 blocks wide: the statistics are smooth at
that scale; full-resolution filters agree to a correlation of 0.99 at a quarter of the cost)."""

_CONTRAST_FLOOR = 0.02  # spread floor, in units of the frame's 1-99 % thermal range
_CONTRAST_CLIP = 6.0


def local_thermal_contrast(
    thermal: np.ndarray,
    labels: np.ndarray,
    windows: tuple[int, ...] = CONTRAST_WINDOWS,
    unknown: int = UNKNOWN,
) -> list[np.ndarray]:
    """Each pixel's thermal value against its label's pixels around it, in units of their spread.

    For a pixel of class ``c`` and a window ``w``: ``(t - mean_c) / (std_c + 0.02)``, where
    ``mean_c`` and ``std_c`` are those of the thermal values of the class-``c`` pixels in the
    ``w x w`` window around the pixel, and ``t`` is scaled by the frame's 1-99 % range of labelled
    values (so the floor 0.02 is 2 % of that range). Clipped to +-6. A wrong label whose pixels
    are hotter or colder than the correctly labelled pixels of its class nearby (a roof or a road
    inside a mapped lawn) stands out; a class with no other pixels in the window has ``z`` of its
    own spread only.

    Vectorised: three ``np.bincount`` over blocks of :data:`CONTRAST_POOL` pixels (count, sum and
    sum of squares per block and class), one box filter per window on the block grid (all classes
    as channels), and one gather per pixel.

    Args:
        thermal: the raw ``(H, W)`` frame (any real dtype).
        labels: uint8 ``(H, W)`` class ids, ``unknown`` where there is no label.
        windows: window sizes in pixels (each >= 1).
        unknown: the id without a label.

    Returns:
        One float32 ``(H, W)`` map per window; 0 where ``labels`` is unknown.

    Raises:
        ValueError: ``thermal`` and ``labels`` differ in shape, or a window is < 1.
    """
    import cv2

    t = np.asarray(thermal, dtype=np.float32)
    labels = np.asarray(labels)
    if t.shape != labels.shape:
        raise ValueError(f"thermal frame {t.shape} and labels {labels.shape} differ in shape")
    if any(int(w) < 1 for w in windows):
        raise ValueError(f"contrast windows must be >= 1 pixel, got {windows}")
    valid = labels != unknown
    if not valid.any():
        return [np.zeros(labels.shape, np.float32) for _ in windows]
    lo, hi = np.percentile(t[valid][::7], (1, 99))
    t = (t - np.float32(lo)) * np.float32(1.0 / max(float(hi - lo), 1e-6))
    ids = np.unique(labels[valid])
    k = int(ids.size) + 1  # the frame's classes, then one channel for unknown pixels
    lut = np.full(256, k - 1, dtype=np.int64)
    lut[ids] = np.arange(k - 1)
    h, w = labels.shape
    p = CONTRAST_POOL
    gh, gw = -(-h // p), -(-w // p)
    block = (np.arange(h)[:, None] // p) * gw + np.arange(w)[None, :] // p
    key = (block * k + lut[labels]).ravel()
    size = gh * gw * k
    tv = t.ravel().astype(np.float64)
    stats = [
        np.bincount(key, weights, size).reshape(gh, gw, k).astype(np.float32)
        for weights in (None, tv, tv * tv)
    ]
    out = []
    for win in windows:
        size_px = max(1, round(int(win) / p))
        count, s1, s2 = (
            cv2.blur(s, (size_px, size_px), borderType=cv2.BORDER_REPLICATE).reshape(gh, gw, k)
            for s in stats
        )
        count = count + np.float32(1e-6)
        mean = s1 / count
        spread = np.sqrt(np.maximum(s2 / count - mean * mean, 0.0)) + np.float32(_CONTRAST_FLOOR)
        z = (t - mean.ravel()[key].reshape(h, w)) / spread.ravel()[key].reshape(h, w)
        z = np.clip(z, -_CONTRAST_CLIP, _CONTRAST_CLIP)
        out.append(np.where(valid, z, 0.0).astype(np.float32))
    return out
