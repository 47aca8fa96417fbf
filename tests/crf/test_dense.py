import numpy as np
import pytest

from autoseg.crf.boundary import boundary_loss, mean_iou
from autoseg.crf.dense import (
    CRFParams,
    dense_crf,
    labels_from_marginals,
    landcover_probabilities,
    load_preset,
    map_probabilities,
    onehot_probabilities,
    preset_names,
    refine_landcover,
    save_preset,
    unary_from_probabilities,
)

DW_OF_CRF7 = np.array([0, 1, 2, 5, 3, 6, 7])  # a dynamic-world id for each crf7 class


def scene(h=128, w=128, seed=0, noise=4.0):
    """A 1 m truth (crf7 ids), 3-band imagery that shows it, and a 10 m label-only land cover."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    truth = np.where(xx < 50 + 10 * np.sin(yy / 9), 0, 1)
    truth = np.where((yy - 90) ** 2 + (xx - 95) ** 2 < 15**2, 5, truth)
    colors = np.array(
        [
            [30, 60, 120],
            [40, 110, 50],
            [120, 160, 60],
            [150, 140, 70],
            [70, 80, 120],
            [200, 90, 80],
            [170, 150, 130],
        ]
    )
    img = colors[truth].transpose(2, 0, 1).astype(np.float32) + rng.normal(0, noise, (3, h, w))
    dw = DW_OF_CRF7[truth]
    coarse = dw[5::10, 5::10].repeat(10, 0).repeat(10, 1)
    coarse = np.pad(
        coarse, ((0, max(0, h - coarse.shape[0])), (0, max(0, w - coarse.shape[1]))), mode="edge"
    )
    return truth, img.astype(np.float32), coarse[:h, :w].astype(np.uint8)


def test_presets_are_the_papers():
    assert {"rgb", "rgbnir", "rgb-wce", "thermal-frame"} <= set(preset_names())
    p = load_preset("rgbnir")
    assert (p.w1, p.w2, p.theta_gamma, p.theta_alpha) == (47.4, 0.14, 61.5, 194.0)
    assert p.theta_beta == (128.0, 0.22, 125.0, 2.71)
    assert p.bands == ("red", "green", "blue", "nir")
    r = load_preset("rgb")
    assert (r.w1, r.w2, r.theta_gamma, r.theta_alpha, r.theta_beta) == (
        47.2,
        2.63,
        33.3,
        149.0,
        (1.14, 1.14, 1.14),
    )


def test_preset_roundtrip_and_errors(tmp_path):
    p = load_preset("rgbnir").with_values(w1=3.5, name="mine")
    path = save_preset(p, tmp_path / "mine.yaml", description="test")
    q = load_preset(path)
    assert q == p and q.extra["description"] == "test"
    with pytest.raises(KeyError, match="unknown CRF preset 'nope'"):
        load_preset("nope")
    (tmp_path / "bad.yaml").write_text(
        "w1: 1\nw2: 1\ntheta_alpha: 1\ntheta_gamma: 1\ntheta_beta: [1, 2]\nbands: [r]\n"
    )
    with pytest.raises(ValueError, match="one bandwidth per band"):
        load_preset(tmp_path / "bad.yaml")
    with pytest.raises(ValueError, match="must be > 0"):
        CRFParams(w1=1, w2=1, theta_alpha=0, theta_gamma=1, theta_beta=(1,))


def test_onehot_and_mapping():
    lab = np.array([[0, 1], [2, 255]])
    p = onehot_probabilities(lab, 3, 0.8)
    assert p.shape == (3, 2, 2)
    np.testing.assert_allclose(p[:, 0, 0], [0.8, 0.1, 0.1])
    np.testing.assert_allclose(p[:, 1, 1], [1 / 3] * 3, rtol=1e-6)
    with pytest.raises(ValueError, match="outside 0..2"):
        onehot_probabilities(np.array([[3]]), 3, 0.8)
    with pytest.raises(ValueError, match=r"\(1/C, 1\)"):
        onehot_probabilities(lab, 3, 0.2)
    # Dynamic World's 9 probabilities -> crf7: grass, crops -> low_vegetation take the maximum;
    # snow drops out (don't-care); renormalised: water 0.4 / 0.7, low_vegetation 0.3 / 0.7
    dw = np.zeros((9, 1, 1), np.float32)
    dw[[2, 4, 8, 0], 0, 0] = [0.3, 0.2, 0.1, 0.4]
    m = map_probabilities(dw, "dynamic-world")
    np.testing.assert_allclose(m[:, 0, 0], [4 / 7, 0, 3 / 7, 0, 0, 0, 0], atol=1e-6)
    probs, valid = landcover_probabilities(
        np.concatenate([np.zeros((1, 1, 1)), dw]), "dynamic-world"
    )
    np.testing.assert_allclose(probs[:, 0, 0], m[:, 0, 0])
    assert valid.all()
    with pytest.raises(ValueError, match="1 band .* or 10"):
        landcover_probabilities(np.zeros((3, 2, 2)), "dynamic-world")
    u = unary_from_probabilities(np.array([[[1.0]], [[0.0]]]))
    assert u.shape == (2, 1) and u.flags.c_contiguous
    np.testing.assert_allclose(u[:, 0], [-np.log(1 + 1e-5), -np.log(1e-5)], rtol=1e-5, atol=1e-7)


def test_merged_classes_take_the_maximum_not_the_sum():
    # grass 0.3 + crops 0.3 (both low_vegetation) against trees 0.4: a sum (0.6) would pick
    # low_vegetation; the maximum, as the paper's presets were tuned, keeps trees
    dw = np.zeros((9, 2, 1), np.float32)
    dw[[1, 2, 4], 0, 0] = [0.4, 0.3, 0.3]
    # second pixel: flooded vegetation (-> wetland) 0.5, shrub 0.2, built 0.1, bare 0.2
    dw[[3, 5, 6, 7], 1, 0] = [0.5, 0.2, 0.1, 0.2]
    m = map_probabilities(dw, "dynamic-world")
    np.testing.assert_allclose(m[:, 0, 0], [0, 0.4 / 0.7, 0.3 / 0.7, 0, 0, 0, 0], atol=1e-6)
    assert labels_from_marginals(m)[0, 0] == 1  # trees
    np.testing.assert_allclose(m[:, 1, 0], [0, 0, 0, 0.2, 0.5, 0.1, 0.2], atol=1e-6)
    np.testing.assert_allclose(m.sum(axis=0), 1.0, atol=1e-6)
    # a pixel with no mass outside ignored classes (snow only) is uniform
    snow = np.zeros((9, 1, 1), np.float32)
    snow[8] = 1.0
    np.testing.assert_allclose(map_probabilities(snow, "dynamic-world")[:, 0, 0], [1 / 7] * 7)


def test_crf_snaps_coarse_land_cover_to_imagery_edges():
    truth, img, coarse = scene()
    probs, valid = landcover_probabilities(coarse[None], "dynamic-world", confidence=0.7)
    before = labels_from_marginals(probs)
    q = dense_crf(probs, img, load_preset("rgb"))
    np.testing.assert_allclose(q.sum(0), 1.0, atol=1e-4)
    after = labels_from_marginals(q, valid)
    assert mean_iou(before, truth, 7) < 0.90
    assert mean_iou(after, truth, 7) > 0.95
    assert boundary_loss(before, truth, 7) > 0.2
    assert boundary_loss(after, truth, 7) < 0.1
    # refine_landcover is the same pass, ids in crf7
    np.testing.assert_array_equal(refine_landcover(coarse[None], img, load_preset("rgb")), after)


def test_height_feature_and_nodata():
    truth, img, coarse = scene(64, 64)
    coarse[:8, :8] = 255
    params = load_preset("rgb").with_values(theta_height=2.0)
    with pytest.raises(ValueError, match="no height"):
        refine_landcover(coarse[None], img, params)
    height = np.where(truth == 5, 8.0, 0.0).astype(np.float32)
    out = refine_landcover(coarse[None], img, params, height=height)
    assert (out[:8, :8] == 255).all() and (out[8:, 8:] != 255).all()


def test_band_count_must_match_preset():
    truth, img, coarse = scene(32, 32)
    with pytest.raises(ValueError, match="4 theta_beta values .* 3 bands"):
        refine_landcover(coarse[None], img, load_preset("rgbnir"))
