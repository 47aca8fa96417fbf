"""Per-pixel confidence (autoseg/confidence/) on hand-built frames."""

import numpy as np
import pytest

from autoseg.confidence import (
    BASE_FEATURES,
    DEFAULT_SIGMA_ATTITUDE_DEG,
    DEFAULT_SIGMA_POSITION_M,
    FEATURES,
    LOGISTIC_INPUTS,
    PRIOR_MODEL,
    Axis,
    ConfidenceModel,
    PoseSigmas,
    TableModel,
    TableTerm,
    base_features,
    boundary_distance,
    confidence_map,
    expected_pixel_error,
    ignore_below,
    model_for,
    model_from_entry,
    pose_sigmas,
    probability,
    stack_features,
    thermal_agreement,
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


def _thermal(shape=(40, 60)):
    """A raw frame whose left half (class 0) is 300 counts colder than its right (class 1)."""
    rng = np.random.default_rng(1)
    t = np.full(shape, 8000.0) + rng.normal(0.0, 20.0, shape)
    t[:, shape[1] // 2 :] += 300.0
    return t.astype(np.uint16)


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
        thermal=_thermal(),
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
        thermal=_thermal(),
    )
    assert sharp[15, 27] > conf[15, 27]


def test_features_are_finite_and_purity_enters():
    projected, depth, regions = _frame()
    purity = np.full(projected.shape, np.nan, dtype=np.float32)
    purity[20:] = 0.6
    phi = stack_features(
        base_features(
            projected,
            projected,
            regions=regions,
            depth=depth,
            purity=purity,
            focal_px=400.0,
            sigmas=PoseSigmas(),
            thermal=_thermal(),
        )
    )
    assert phi.shape == (len(FEATURES), 40, 60) and np.isfinite(phi).all()
    i = FEATURES.index("purity")
    assert phi[i, 10, 10] == 1.0 and phi[i, 30, 10] == pytest.approx(0.6)


def test_class_weights_shift_the_probability():
    projected, depth, regions = _frame()
    model = ConfidenceModel(weights=PRIOR_MODEL.weights, class_weights={1: -3.0})
    kw = dict(
        regions=regions,
        depth=depth,
        purity=None,
        focal_px=400.0,
        sigmas=PoseSigmas(),
        thermal=_thermal(),
    )
    a = confidence_map(projected, projected, model=PRIOR_MODEL, **kw)
    b = confidence_map(projected, projected, model=model, **kw)
    assert (b[10:, 31:] < a[10:, 31:]).all() and (b[10:, :29] == a[10:, :29]).all()


def test_fitted_models_exist_for_the_class_sets():
    for cs in ("cm6", "cm5", "cm3"):
        m = model_for(cs)
        # CM-5 keeps the logistic model: its table fit did not converge (docs/results.md)
        assert isinstance(m, ConfidenceModel if cs == "cm5" else TableModel), cs
        assert "fit_confidence.py" in m.source
        assert "--campaign /tmp/a10/tune" in m.source  # fitted on the tuning campaign only
        assert "demo" not in m.source and "other" not in m.source
    assert model_for("no-such-set") is PRIOR_MODEL


def test_axis_bins_uniformly_and_clamps_outside_the_range():
    axis = Axis("z_projected", 0.0, 2.0, 4)
    x = np.array([-5.0, 0.0, 0.49, 0.5, 1.99, 2.0, 9.0], dtype=np.float32)
    np.testing.assert_array_equal(axis.index(x), [0, 0, 0, 1, 3, 3, 3])
    binary = Axis("agree", 0.0, 1.0, 2)
    np.testing.assert_array_equal(binary.index(np.array([0.0, 1.0])), [0, 1])
    with pytest.raises(ValueError, match="unknown confidence feature"):
        Axis("no-such-feature", 0.0, 1.0, 4)
    with pytest.raises(ValueError, match="hi > lo"):
        Axis("purity", 1.0, 1.0, 4)


def _two_term_model():
    """Class 3 and 7 rows, a by-class 1-D term and a shared 2-D term."""
    z = TableTerm(
        (Axis("z_refined", 0.0, 2.0, 2),),
        np.array([[-1.0, 1.0], [-2.0, 2.0], [0.0, 0.5]], np.float32),  # class 3, 7, other
    )
    pair = TableTerm(
        (Axis("agree", 0.0, 1.0, 2), Axis("purity", 0.0, 1.0, 2)),
        np.array([[0.0, 0.1, 0.2, 0.3]], np.float32),
        by_class=False,
    )
    return TableModel(bias=0.25, class_ids=(3, 7), terms=(z, pair), source="by hand")


def test_table_model_adds_one_cell_per_term_and_class():
    model = _two_term_model()
    labels = np.array([[3, 7, 9, 255]], np.uint8)
    feats = {
        "z_refined": np.array([[0.2, 1.5, 1.5, 0.0]], np.float32),
        "agree": np.array([[1.0, 0.0, 1.0, 1.0]], np.float32),
        "purity": np.array([[0.9, 0.2, 0.4, 1.0]], np.float32),
    }
    # class 3 z-bin 0 (-1.0) + agree 1 purity 1 (0.3); class 7 z-bin 1 (2.0) + (0, 0) 0.0;
    # class 9 has no row: the last one (0.5), + agree 1 purity 0 (0.2)
    np.testing.assert_allclose(
        model.logit(feats, labels)[0, :3], [0.25 - 1.0 + 0.3, 0.25 + 2.0, 0.25 + 0.5 + 0.2]
    )
    p = probability(feats, labels, model)
    np.testing.assert_allclose(p[0, :3], 1 / (1 + np.exp(-model.logit(feats, labels)[0, :3])))
    assert p[0, 3] == 0.0  # unknown
    with pytest.raises(TypeError, match="base_features"):
        probability(np.zeros((len(FEATURES), 1, 4), np.float32), labels, model)
    with pytest.raises(ValueError, match="expected"):
        TableModel(0.0, (3,), model.terms)  # the by-class table has 3 rows, 2 expected


def test_table_model_round_trips_through_json_and_old_files_still_load():
    import json

    model = _two_term_model()
    entry = json.loads(json.dumps(model.to_json()))
    back = model_from_entry(entry, "by hand")
    assert isinstance(back, TableModel) and back.class_ids == (3, 7) and back.bias == 0.25
    for a, b in zip(model.terms, back.terms, strict=True):
        assert a.axes == b.axes and a.by_class == b.by_class
        np.testing.assert_array_equal(a.table, b.table)
    # a logistic entry (the model file before the tables) still loads as the logistic model
    old = {
        "weights": dict(zip(FEATURES, PRIOR_MODEL.weights, strict=True)),
        "class_weights": {"1": -3.0},
    }
    logistic = model_from_entry(old, "old file")
    assert isinstance(logistic, ConfidenceModel) and logistic.class_weights == {1: -3.0}
    assert logistic.weights == PRIOR_MODEL.weights
    # logistic weights over another feature list: the prior stands in
    assert model_from_entry({"weights": {"bias": 1.0}}) is PRIOR_MODEL


def test_both_models_take_the_same_base_features():
    projected, depth, regions = _frame()
    kw = dict(
        regions=regions,
        depth=depth,
        purity=None,
        focal_px=400.0,
        sigmas=PoseSigmas(),
        thermal=_thermal(),
    )
    base = base_features(projected, projected, **kw)
    assert tuple(base) == BASE_FEATURES
    stacked = stack_features(base)
    # the logistic model stacks the inputs it was fitted on, in its order, after the bias
    assert FEATURES[1 : 1 + len(LOGISTIC_INPUTS)] == LOGISTIC_INPUTS
    assert set(LOGISTIC_INPUTS) < set(BASE_FEATURES)
    for i, f in enumerate(LOGISTIC_INPUTS, start=1):
        np.testing.assert_array_equal(stacked[i], base[f])
    np.testing.assert_allclose(
        probability(base, projected, PRIOR_MODEL), probability(stacked, projected, PRIOR_MODEL)
    )


def test_ignore_below_writes_unknown_under_the_threshold():
    labels = np.array([[1, 2, 3]], dtype=np.uint8)
    conf = np.array([[10, 153, 200]], dtype=np.uint8)  # 153 = 0.6 x 255
    np.testing.assert_array_equal(ignore_below(labels, conf, 0.6), [[255, 2, 3]])
    np.testing.assert_array_equal(ignore_below(labels, conf, 0.0), labels)
    with pytest.raises(ValueError, match="probability in"):
        ignore_below(labels, conf, 60)


def _missed_road():
    """Trees (14 C) | low vegetation (8 C) with a built block (21 C) and a hot road the labels miss.

    Counts as the generated frames: 55 per kelvin around 8000, 5 counts of noise plus 0.4 K of
    texture. The labels are right except the 3 px road across the low vegetation, which they call
    low vegetation (a 10 m land cover loses thin roads).
    """
    rng = np.random.default_rng(4)
    truth = np.full((120, 160), 2, dtype=np.uint8)
    truth[:, :60] = 1
    truth[80:110, 100:150] = 3
    truth[20:23, 60:] = 3  # the road
    temp = np.array([18.0, 14.0, 8.0, 21.0])[truth] + rng.normal(0.0, 0.4, truth.shape)
    raw = (8000 + 55.0 * (temp - 10.0) + rng.normal(0.0, 5.0, truth.shape)).astype(np.uint16)
    labels = truth.copy()
    labels[20:23, 60:] = 2
    return raw, truth, labels


def test_thermal_agreement_separates_a_missed_road_from_the_right_labels():
    raw, truth, labels = _missed_road()
    post, margin = thermal_agreement(raw, labels)
    wrong = labels != truth
    # the road's pixels are far more typical of the built class than of low vegetation
    assert np.median(margin[wrong]) < -0.5 and np.median(post[wrong]) < np.log(0.25)
    assert np.percentile(margin[~wrong], 1) > 0.5 and np.percentile(post[~wrong], 1) > np.log(0.8)
    # every wrong pixel ranks below 99.9 % of the right ones
    assert margin[wrong].max() < np.percentile(margin[~wrong], 0.1)
    # only the order and spacing of values matter: a gain and an offset change nothing
    post2, margin2 = thermal_agreement(raw.astype(np.float64) * 0.02 - 40.0, labels)
    assert np.mean(np.isclose(post2, post, atol=1e-4)) > 0.999
    unknown = labels.copy()
    unknown[:10] = 255
    p3, m3 = thermal_agreement(raw, unknown)
    assert (p3[:10] == 0).all() and (m3[:10] == 0).all()
    with pytest.raises(ValueError, match="differ in shape"):
        thermal_agreement(raw[:-1], labels)


def test_the_fitted_model_gives_the_missed_road_a_low_confidence():
    raw, truth, labels = _missed_road()
    kw = dict(
        regions=np.zeros(labels.shape, np.uint8),
        depth=np.full(labels.shape, 90.0, np.float32),
        purity=None,
        focal_px=500.0,
        sigmas=PoseSigmas(),
        thermal=raw,
    )
    model = model_for("cm6")
    conf = confidence_map(labels, labels, model=model, **kw)
    wrong = labels != truth
    interior = boundary_distance(labels) > 10  # the road is 10+ px from the other boundaries
    assert np.median(conf[wrong]) < 0.5 * np.median(conf[~wrong & interior])
    # without the thermal terms the road looks as sure as the field around it
    assert isinstance(model, TableModel)
    blind = TableModel(
        model.bias,
        model.class_ids,
        tuple(t for t in model.terms if not any(a.feature.startswith("thermal") for a in t.axes)),
    )
    assert len(blind.terms) < len(model.terms)
    flat = confidence_map(labels, labels, model=blind, **kw)
    ring = ~wrong & (truth == 2) & (boundary_distance(labels) < 3)
    assert np.median(flat[wrong]) >= np.median(flat[ring]) - 5


def test_fitted_models_are_calibrated_on_held_out_frames():
    """The fit's own held-out check (bench/fit_confidence.py: fit on even frames, score on odd)."""
    import json
    from importlib import resources

    fitted = json.loads(resources.files("autoseg.data").joinpath("confidence.json").read_text())
    for cs, floor in (("cm6", 0.86), ("cm5", 0.96), ("cm3", 0.99)):
        check = fitted["models"][cs]["fit"]["held_out_odd_frames"]
        for refiner in ("crf", "felzenszwalb", "slic", "none"):
            acc, kept, ece = (check[refiner][k] for k in ("accuracy", "kept_80", "ece"))
            assert kept >= floor and kept > acc, (cs, refiner, check[refiner])
            assert ece < 0.06, (cs, refiner, check[refiner])
    # CM-6: the tables beat the logistic model on the same split (measured: crf 0.916 / 0.903)
    cm6 = fitted["models"]["cm6"]
    assert cm6["kind"] == "tables"
    tables, logistic = cm6["fit"]["held_out_odd_frames"], cm6["fit"]["held_out_odd_frames_logistic"]
    assert tables["crf"]["kept_80"] >= logistic["crf"]["kept_80"] + 0.01
    assert tables["crf"]["kept_80"] >= 0.91 and tables["crf"]["ece"] < 0.02


def test_confidence_is_calibrated_on_a_campaign_it_was_not_fitted_on(tiny_campaign, tmp_path):
    """The tiny campaign (seed 5) is no tuning campaign: calibration and ranking hold there."""
    from autoseg import thermal
    from autoseg.campaign import load_campaign
    from autoseg.metrics import accuracy_at_coverage, confidence_histogram, reliability
    from autoseg.outputs import read_label_png
    from autoseg.pipeline import LabelSettings, campaign_labeler, frame_poses
    from autoseg.site import load_prepared_terrain, prepare_terrain

    camp = load_campaign(tiny_campaign)
    terrain, meta = load_prepared_terrain(prepare_terrain(camp, tmp_path / "cache"))
    traj = camp.trajectories[0]
    poses = frame_poses(camp, traj, traj.frames, terrain)
    lut = camp.config.labels.lookup_table("cm6")
    hist = np.zeros((256, 2), np.int64)
    settings = LabelSettings(refiner="felzenszwalb", class_set="cm6")
    with campaign_labeler(camp, terrain, meta["landcover_scheme"], settings) as labeler:
        for frame, pose in zip(traj.frames, poses, strict=True):
            result = labeler.label(thermal.read_frame(frame.path), pose)
            truth = lut[read_label_png(frame.label_path)]
            hist += confidence_histogram(result.confidence, result.refined == truth, truth != 255)
    acc = hist[:, 1].sum() / hist.sum()
    kept = accuracy_at_coverage(hist, 0.8)
    ece = reliability(hist)["ece"]
    print(f"tiny, felzenszwalb, CM-6: accuracy {acc:.3f}, kept 80 % {kept:.3f}, ECE {ece:.3f}")
    assert kept > acc + 0.1  # measured: accuracy 0.731, kept 80 % 0.891 (logistic: 0.889)
    # another preset (160 x 128, 4 frames): less well calibrated than the 640 x 512 campaigns
    # (tables: ECE 0.040 measured, the logistic model 0.103, against 0.01-0.02 on held-out tune
    # frames), within 0.08
    assert ece < 0.08


def test_confidence_changes_no_label_and_no_input():
    raw, truth, labels = _missed_road()
    projected = truth.copy()
    inputs = dict(
        regions=np.zeros(labels.shape, np.uint8),
        depth=np.full(labels.shape, 90.0, np.float32),
        purity=np.full(labels.shape, 0.8, np.float32),
        thermal=raw,
    )
    before = {k: v.copy() for k, v in inputs.items()}
    refined = labels.copy()
    confidence_map(
        projected, refined, focal_px=500.0, sigmas=PoseSigmas(), model=model_for("cm6"), **inputs
    )
    assert (refined == labels).all() and (projected == truth).all()
    for k, v in inputs.items():
        np.testing.assert_array_equal(v, before[k])
