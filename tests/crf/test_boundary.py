import numpy as np
import pytest

from autoseg.crf.boundary import (
    boundary_f1,
    boundary_loss,
    class_weights,
    mean_iou,
    weighted_cross_entropy,
)


def stripe(right_edge, h=8, w=30):
    lab = np.zeros((h, w), np.int64)
    lab[:, 10 : right_edge + 1] = 1
    return lab


def test_identical_maps_have_zero_loss():
    gt = stripe(19)
    assert boundary_loss(gt, gt, 2) == 0.0


def test_shift_within_tolerance_is_free_beyond_it_costs():
    gt = stripe(19)
    # boundary bands (theta0=3): class 1 cols 10 and 19, class 0 cols 9 and 20; tolerance
    # theta=5 accepts a predicted boundary within 2 columns of a true one.
    assert boundary_loss(stripe(21), gt, 2) == 0.0
    # right edge moved by 3: per class, one of two boundary columns matches -> P = R = 0.5
    np.testing.assert_allclose(boundary_f1(stripe(22), gt, 2), [0.5, 0.5])
    assert boundary_loss(stripe(22), gt, 2) == pytest.approx(0.5)


def test_missing_class_and_absent_classes():
    gt = stripe(19)
    pred = np.zeros_like(gt)  # class 1 never predicted
    f1 = boundary_f1(pred, gt, 3)
    assert f1[0] == 0.0 and f1[1] == 0.0 and np.isnan(f1[2])  # class 2: in neither map
    assert boundary_loss(pred, gt, 3) == 1.0


def test_soft_prediction_equals_hard_for_onehot():
    gt = stripe(19)
    pred = stripe(22)
    soft = np.stack([pred == 0, pred == 1]).astype(np.float32)
    assert boundary_loss(soft, gt, 2) == pytest.approx(boundary_loss(pred, gt, 2))


def test_ignore_pixels_create_no_boundary():
    gt = stripe(19)
    gt_ign = gt.copy()
    gt_ign[:, 25:] = 255  # an ignored block inside class 0: no boundary there
    assert boundary_loss(gt, gt_ign, 2) == 0.0
    with pytest.raises(ValueError, match="outside 0..1"):
        boundary_loss(gt, gt + 1, 2)


def test_weighted_cross_entropy_hand_computed():
    target = np.array([[0, 0, 0, 1]])
    probs = np.array([[[0.5, 0.5, 0.5, 0.25]], [[0.5, 0.5, 0.5, 0.75]]])
    w = class_weights(target, 2)
    np.testing.assert_allclose(w, [4 / 6, 4 / 2])  # N / (K n_c)
    expected = (3 * (2 / 3) * -np.log(0.5) + 2 * -np.log(0.75)) / (3 * (2 / 3) + 2)
    assert weighted_cross_entropy(probs, target) == pytest.approx(expected, rel=1e-6)


def test_mean_iou_hand_computed():
    t = np.array([0, 0, 1, 1, 255])
    p = np.array([0, 1, 1, 1, 0])
    # class 0: inter 1, union 2; class 1: inter 2, union 3; class 2 absent: left out
    assert mean_iou(p, t, 3) == pytest.approx((0.5 + 2 / 3) / 2)
