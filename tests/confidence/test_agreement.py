"""Local thermal contrast (autoseg/confidence/agreement.py) against an independent computation."""

import numpy as np
import pytest
from scipy.ndimage import uniform_filter

from autoseg.confidence import local_thermal_contrast


def _reference(raw: np.ndarray, labels: np.ndarray, window: int) -> np.ndarray:
    """Full-resolution per-class window statistics, one scipy box filter per class and moment."""
    t = raw.astype(np.float64)
    valid = labels != 255
    lo, hi = np.percentile(t[valid][::7], (1, 99))
    t = (t - lo) / (hi - lo)
    z = np.zeros(labels.shape)
    for c in np.unique(labels[valid]):
        m = (labels == c).astype(np.float64)
        n = uniform_filter(m, window, mode="nearest") + 1e-6
        mean = uniform_filter(m * t, window, mode="nearest") / n
        var = uniform_filter(m * t * t, window, mode="nearest") / n - mean**2
        zc = (t - mean) / (np.sqrt(np.maximum(var, 0)) + 0.02)
        z = np.where(labels == c, np.clip(zc, -6, 6), z)
    return z


def _lawn_with_roofs() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 10 m land cover's view of a suburb: lawn everywhere, two hot roofs it calls lawn too,
    and a mapped built block on the right. Returns (raw counts, truth, labels)."""
    rng = np.random.default_rng(4)
    h, w = 240, 320
    truth = np.full((h, w), 2, np.uint8)  # low vegetation
    truth[60:84, 50:80] = 3  # roofs the map missed
    truth[150:170, 120:146] = 3
    truth[:, 250:] = 3  # the built block the map has
    raw = np.where(truth == 3, 7600.0, 7300.0) + rng.normal(0, 25, (h, w))
    labels = np.full((h, w), 2, np.uint8)
    labels[:, 250:] = 3
    labels[:8] = 255
    return raw.astype(np.uint16), truth, labels


def test_contrast_agrees_with_full_resolution_window_statistics():
    raw, _, labels = _lawn_with_roofs()
    for window, z in zip((31, 63), local_thermal_contrast(raw, labels, (31, 63)), strict=True):
        ref = _reference(raw, labels, window)
        valid = labels != 255
        assert z.dtype == np.float32 and z.shape == labels.shape
        # the block grid (4 px) reads each pixel's statistics at its block: close, not equal
        assert np.corrcoef(z[valid], ref[valid])[0, 1] > 0.98
        assert np.median(np.abs(z - ref)[valid]) < 0.1


def test_missed_roofs_stand_out_of_the_lawn_around_them():
    raw, truth, labels = _lawn_with_roofs()
    z31, z63 = local_thermal_contrast(raw, labels)
    wrong = (labels != truth) & (labels != 255)
    right = (labels == truth) & (labels != 255)
    # the 63 px window sees the lawn around a 24 x 30 px roof: 9 in 10 roof pixels are hotter
    # than 99 % of the right lawn pixels
    assert np.median(z63[wrong]) > 2.0 and np.median(np.abs(z63[right])) < 1.0
    assert np.mean(z63[wrong] > np.percentile(z63[right], 99)) > 0.9
    # the 31 px window is mostly roof there: weaker, still twice the typical lawn value
    assert np.median(z31[wrong]) > 2.0 * np.median(np.abs(z31[right]))
    assert (z31[labels == 255] == 0).all() and (z63[labels == 255] == 0).all()
    # a gain and an offset of the counts change nothing (the frame's own range scales t)
    again = local_thermal_contrast(raw.astype(np.float64) * 0.04 - 273.15, labels)
    np.testing.assert_allclose(again[0], z31, atol=1e-3)


def test_contrast_rejects_bad_inputs_and_handles_empty_frames():
    raw, _, labels = _lawn_with_roofs()
    with pytest.raises(ValueError, match="differ in shape"):
        local_thermal_contrast(raw[:-1], labels)
    with pytest.raises(ValueError, match=">= 1 pixel"):
        local_thermal_contrast(raw, labels, (0,))
    empty = local_thermal_contrast(raw, np.full(labels.shape, 255, np.uint8))
    assert all((z == 0).all() for z in empty)
    one = local_thermal_contrast(raw, np.full(labels.shape, 2, np.uint8), (31,))[0]
    assert np.isfinite(one).all() and np.abs(one).max() <= 6.0
