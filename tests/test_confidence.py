"""Per-pixel confidence (autoseg/confidence.py) on hand-built frames."""

import numpy as np
import pytest

from autoseg.confidence import (
    DEFAULT_SIGMA_ATTITUDE_DEG,
    DEFAULT_SIGMA_POSITION_M,
    FEATURES,
    PRIOR_MODEL,
    ConfidenceModel,
    PoseSigmas,
    boundary_distance,
    confidence_map,
    expected_pixel_error,
    features,
    ignore_below,
    model_for,
    pose_sigmas,
)


def test_expected_pixel_error_from_pose_sigmas_and_range():
    depth = np.array([[100.0, 0.0]], dtype=np.float32)
    sigma = expected_pixel_error(depth, 500.0, PoseSigmas(1.0, 0.5), landcover_m=0.0)
    # 500 * sqrt(0.5 deg ** 2 + (1 m / 100 m) ** 2); no range: the attitude term alone
    np.testing.assert_allclose(sigma, [[6.636, 4.363]], rtol=1e-3)
    coarse = expected_pixel_error(depth, 500.0, PoseSigmas(1.0, 0.5), landcover_m=10.0)
    assert coarse[0, 0] == pytest.approx(
        500 * np.hypot(np.deg2rad(0.5), np.hypot(1, 5) / 100), 1e-4
    )
    with pytest.raises(ValueError, match="sigma_position_m"):
        PoseSigmas(0.0, 0.5)


def test_pose_sigmas_read_the_campaign_or_the_documented_defaults(tiny_campaign):
    from autoseg.campaign import load_campaign

    config = load_campaign(tiny_campaign).config
    assert pose_sigmas(config) == PoseSigmas(DEFAULT_SIGMA_POSITION_M, DEFAULT_SIGMA_ATTITUDE_DEG)
    given = config.model_copy(
        update={"poses": config.poses.model_copy(update={"sigma_position_m": 0.05})}
    )
    assert pose_sigmas(given).position_m == 0.05


def test_boundary_distance_counts_unknown_as_a_neighbour_class():
    labels = np.zeros((1, 9), dtype=np.uint8)
    labels[0, 6:] = 255
    np.testing.assert_array_equal(boundary_distance(labels), [[5, 4, 3, 2, 1, 0, 0, 1, 2]])
    assert (boundary_distance(np.ones((3, 3), np.uint8)) == 3).all()  # no boundary: far


def _frame():
    projected = np.zeros((40, 60), dtype=np.uint8)
    projected[:, 30:] = 1
    projected[:5] = 255
    depth = np.full((40, 60), 80.0, dtype=np.float32)
    regions = np.zeros((40, 60), dtype=np.uint8)
    return projected, depth, regions


def test_confidence_falls_at_boundaries_on_disagreement_and_is_zero_where_unknown():
    projected, depth, regions = _frame()
    refined = projected.copy()
    refined[20:, 25:30] = 1  # the refiner moved the boundary on the lower half
    conf = confidence_map(
        projected,
        refined,
        regions=regions,
        depth=depth,
        purity=None,
        focal_px=400.0,
        sigmas=PoseSigmas(),
        model=PRIOR_MODEL,
    )
    assert conf.dtype == np.uint8 and conf.shape == projected.shape
    assert (conf[:5] == 0).all()  # unknown
    assert conf[15, 5] > conf[15, 29]  # far from the boundary > on it
    assert conf[15, 27] > conf[30, 27]  # agreement > disagreement at the same distance
    # a smaller pose error means a boundary pixel is more trustworthy
    sharp = confidence_map(
        projected,
        refined,
        regions=regions,
        depth=depth,
        purity=None,
        focal_px=400.0,
        sigmas=PoseSigmas(0.05, 0.02),
        model=PRIOR_MODEL,
    )
    assert sharp[15, 27] > conf[15, 27]


def test_features_are_finite_and_purity_enters():
    projected, depth, regions = _frame()
    purity = np.full(projected.shape, np.nan, dtype=np.float32)
    purity[20:] = 0.6
    phi = features(
        projected,
        projected,
        regions=regions,
        depth=depth,
        purity=purity,
        focal_px=400.0,
        sigmas=PoseSigmas(),
    )
    assert phi.shape == (len(FEATURES), 40, 60) and np.isfinite(phi).all()
    i = FEATURES.index("purity")
    assert phi[i, 10, 10] == 1.0 and phi[i, 30, 10] == pytest.approx(0.6)


def test_class_weights_shift_the_probability():
    projected, depth, regions = _frame()
    model = ConfidenceModel(weights=PRIOR_MODEL.weights, class_weights={1: -3.0})
    kw = dict(regions=regions, depth=depth, purity=None, focal_px=400.0, sigmas=PoseSigmas())
    a = confidence_map(projected, projected, model=PRIOR_MODEL, **kw)
    b = confidence_map(projected, projected, model=model, **kw)
    assert (b[10:, 31:] < a[10:, 31:]).all() and (b[10:, :29] == a[10:, :29]).all()


def test_fitted_models_exist_for_the_class_sets():
    for cs in ("cm6", "cm5", "cm3"):
        m = model_for(cs)
        assert m is not PRIOR_MODEL and "fit_confidence.py" in m.source
    assert model_for("no-such-set") is PRIOR_MODEL


def test_ignore_below_writes_unknown_under_the_threshold():
    labels = np.array([[1, 2, 3]], dtype=np.uint8)
    conf = np.array([[10, 153, 200]], dtype=np.uint8)  # 153 = 0.6 x 255
    np.testing.assert_array_equal(ignore_below(labels, conf, 0.6), [[255, 2, 3]])
    np.testing.assert_array_equal(ignore_below(labels, conf, 0.0), labels)
    with pytest.raises(ValueError, match="probability in"):
        ignore_below(labels, conf, 60)
