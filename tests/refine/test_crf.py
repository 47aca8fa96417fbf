import numpy as np
import pytest
from scipy.ndimage import gaussian_filter, shift

from autoseg.crf.boundary import mean_iou
from autoseg.refine.crf import CRFRefiner, boundary_confidence, class_boundaries
from autoseg.refine.registry import LabelRefiner, make_refiner


def frame(h=240, w=320, seed=0, offset=(5, 7)):
    """A thermal-like frame of a CM-6 scene and its projection misplaced by a pose error."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    truth = np.full((h, w), 2, np.uint8)  # low vegetation
    truth[yy < 60 + 0.05 * xx] = 5  # sky above a tilted horizon
    truth[(yy > 120) & (xx < 140 + 20 * np.sin(yy / 15))] = 0  # water with a wavy shore
    truth[(yy - 170) ** 2 + (xx - 240) ** 2 < 35**2] = 1  # a tree clump
    temps = np.array([40.0, 120.0, 170.0, 0, 0, 20.0])
    raw = temps[truth] + rng.normal(0, 6, (h, w))
    img = np.clip(gaussian_filter(raw, 1.0), 0, 255).astype(np.uint8)
    proj = shift(truth, offset, order=0, mode="nearest").astype(np.uint8)
    proj[-10:, :30] = 255  # ground the rasters do not cover
    return img, proj, truth


def test_registered_as_label_refiner():
    r = make_refiner("crf")
    assert isinstance(r, CRFRefiner) and isinstance(r, LabelRefiner) and r.name == "crf"
    with pytest.raises(ValueError, match="one band"):
        CRFRefiner(preset="rgb")


def test_confidence_falls_near_boundaries():
    lab = np.zeros((5, 8), np.uint8)
    lab[:, 4:] = 1
    lab[0, 0] = 255
    e = class_boundaries(lab)
    assert e[:, 3:5].all() and not e[:, :3].any() and not e[:, 5:].any()
    c = boundary_confidence(lab, min_confidence=0.4, max_confidence=0.9, width=2.0)
    np.testing.assert_allclose(c[2, 3], 0.4)
    np.testing.assert_allclose(c[2, 1], 0.4 + 0.5 * (1 - np.exp(-1.0)), rtol=1e-6)
    assert c[2, 0] > c[2, 1] > c[2, 2] > c[2, 3]


def test_crf_snaps_misplaced_projection_to_thermal_edges():
    img, proj, truth = frame()
    out = CRFRefiner().refine(img, proj)
    ok = proj != 255
    before = mean_iou(np.where(ok, proj, 255), np.where(ok, truth, 255), 6)
    after = mean_iou(np.where(ok, out, 255), np.where(ok, truth, 255), 6)
    assert before < 0.90
    assert after > before + 0.05, (before, after)
    assert (out[-10:, :30] == 255).all() and (out[ok] != 255).all()
    assert set(np.unique(out[ok])) <= set(np.unique(proj[ok]))


def test_trivial_and_bad_inputs():
    img = np.zeros((20, 30), np.uint8)
    proj = np.full((20, 30), 3, np.uint8)
    np.testing.assert_array_equal(CRFRefiner().refine(img, proj), proj)
    with pytest.raises(ValueError, match="same \\(H, W\\)"):
        CRFRefiner().refine(img, proj[:10])
    with pytest.raises(ValueError, match="min_confidence"):
        CRFRefiner(min_confidence=0.95)


def test_unary_settings_from_the_preset_refiner_block(tmp_path):
    from autoseg.crf.dense import load_preset, save_preset

    p = load_preset("thermal-frame").with_values(
        extra={"refiner": {"min_confidence": 0.3, "max_confidence": 0.6, "boundary_width": 2.0}}
    )
    path = save_preset(p, tmp_path / "tuned.yaml")
    r = CRFRefiner(preset=str(path))
    assert (r.min_confidence, r.max_confidence, r.boundary_width) == (0.3, 0.6, 2.0)
    assert CRFRefiner(preset=str(path), max_confidence=0.7).max_confidence == 0.7  # caller wins
    bad = p.with_values(extra={"refiner": {"min_confidenc": 0.3}})
    with pytest.raises(ValueError, match="unknown refiner keys"):
        CRFRefiner(params=bad)


def test_downsampled_mean_field_agrees_with_full_resolution():
    img, proj, truth = frame(h=512, w=640, seed=1, offset=(9, 12))
    ok = proj != 255
    full = CRFRefiner(downsample=1).refine(img, proj)
    before = mean_iou(np.where(ok, proj, 255), np.where(ok, truth, 255), 6)
    for mode in ("unary", "bilinear"):
        coarse = CRFRefiner(downsample=2, upsample=mode).refine(img, proj)
        # measured: 0.998 of the known pixels on this frame (0.991 on the generated `tune` campaign)
        assert (coarse[ok] == full[ok]).mean() > 0.99, mode
        after = mean_iou(np.where(ok, coarse, 255), np.where(ok, truth, 255), 6)
        assert after > before + 0.1, (mode, before, after)
        assert (coarse[~ok] == 255).all() and set(np.unique(coarse[ok])) <= set(np.unique(proj[ok]))
    # the negative control: labels of a frame shifted further disagree far more than that
    img2, proj2, _ = frame(h=512, w=640, seed=1, offset=(30, 40))
    other = CRFRefiner(downsample=2).refine(img2, proj2)
    both = ok & (proj2 != 255)
    assert (other[both] == full[both]).mean() < 0.97


def test_resolution_options_override_the_preset_and_are_validated():
    assert CRFRefiner().params.downsample == 2  # the thermal-frame preset's default
    assert CRFRefiner(downsample=1).params.downsample == 1  # the full-resolution CRF
    assert CRFRefiner(upsample="unary").params.upsample == "unary"
    with pytest.raises(ValueError, match="downsample must be a whole number from 1"):
        CRFRefiner(downsample=0)
    with pytest.raises(ValueError, match="downsample must be a whole number from 1"):
        make_refiner("crf", downsample=1.5)
    with pytest.raises(ValueError, match="upsample must be one of"):
        CRFRefiner(upsample="nearest")
    assert CRFRefiner(iterations=3).params.iterations == 3
    with pytest.raises(ValueError, match="iterations must be >= 1"):
        CRFRefiner(iterations=0)
    with pytest.raises(ValueError, match="iterations must be a whole number"):
        CRFRefiner(iterations="5")
