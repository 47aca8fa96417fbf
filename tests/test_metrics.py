"""Confusion matrices, IoU and the mIoUs on hand-computed cases (autoseg/metrics/)."""

import json
import math

import numpy as np
import pytest

from autoseg.metrics import (
    MISSED,
    ConfusionAccumulator,
    confusion_matrix,
    iou_per_class,
    mean_iou,
    summarize,
)

U = 255


def test_confusion_matrix_three_classes_hand_computed():
    truth = np.array([0, 0, 0, 1, 1, 2, U, 0])
    pred = np.array([0, 0, 1, 1, 2, 2, 1, U])
    cm = confusion_matrix(pred, truth, 3)
    assert cm.dtype == np.int64 and cm.shape == (3, 4)
    # rows truth, columns prediction, last column: predicted unknown; truth 255 left out
    np.testing.assert_array_equal(cm, [[2, 1, 0, 1], [0, 1, 1, 0], [0, 0, 1, 0]])
    assert cm[0, MISSED] == 1
    # IoU0 = 2 / (2 + 0 + 2) (the unknown prediction is a miss), IoU1 = 1/3, IoU2 = 1/2
    np.testing.assert_allclose(iou_per_class(cm), [0.5, 1 / 3, 0.5])
    assert mean_iou(cm) == pytest.approx(4 / 9)


def test_two_classes_2d_input():
    truth = np.array([[0, 0, 1], [1, 1, 1]], dtype=np.uint8)
    pred = np.array([[0, 1, 1], [1, 0, 1]], dtype=np.uint8)
    cm = confusion_matrix(pred, truth, 2)
    np.testing.assert_array_equal(cm, [[1, 1, 0], [1, 3, 0]])
    # IoU0 = 1 / (1 + 1 + 1), IoU1 = 3 / (3 + 1 + 1)
    np.testing.assert_allclose(iou_per_class(cm), [1 / 3, 3 / 5])
    assert mean_iou(cm) == pytest.approx((1 / 3 + 3 / 5) / 2)


def test_absent_class_is_nan_and_left_out_of_the_mean():
    truth = np.array([0, 0, 1, 1])
    pred = np.array([0, 1, 1, 1])
    cm = confusion_matrix(pred, truth, 3)
    iou = iou_per_class(cm)
    assert math.isnan(iou[2])
    np.testing.assert_allclose(iou[:2], [1 / 2, 2 / 3])
    assert mean_iou(cm) == pytest.approx((1 / 2 + 2 / 3) / 2)


def test_class_only_predicted_counts_with_iou_zero():
    cm = confusion_matrix(np.array([2, 0]), np.array([0, 0]), 3)
    np.testing.assert_allclose(iou_per_class(cm)[[0, 2]], [0.5, 0.0])
    assert math.isnan(iou_per_class(cm)[1])
    assert mean_iou(cm) == pytest.approx(0.25)


def test_no_valid_pixels():
    cm = confusion_matrix(np.array([0, 1]), np.array([U, U]), 2)
    assert cm.sum() == 0
    assert math.isnan(mean_iou(cm))


def test_square_matrix_accepted():
    np.testing.assert_allclose(iou_per_class(np.array([[3, 1], [0, 4]])), [3 / 4, 4 / 5])


def test_bad_inputs():
    with pytest.raises(ValueError, match="differ in shape"):
        confusion_matrix(np.zeros(3, int), np.zeros(4, int), 2)
    with pytest.raises(ValueError, match=r"ground truth holds ids \[7\]"):
        confusion_matrix(np.zeros(2, int), np.array([0, 7]), 3)
    with pytest.raises(ValueError, match=r"prediction holds ids \[5\]"):
        confusion_matrix(np.array([5, 0]), np.array([0, 0]), 3)
    with pytest.raises(ValueError, match="integer"):
        confusion_matrix(np.zeros(2), np.zeros(2), 3)
    with pytest.raises(ValueError, match="shape"):
        iou_per_class(np.zeros((3, 5)))


def _trajectories():
    # trajectory A: all water, all right -> IoU0 = 1, class 1 absent -> mIoU 1
    acc_a = ConfusionAccumulator(2)
    acc_a.update(np.array([0, 0]), np.array([0, 0]))
    acc_a.update(np.array([0, 0]), np.array([0, 0]))
    # trajectory B: everything predicted land -> IoU0 = 0, IoU1 = 2 / 4 -> mIoU 0.25
    acc_b = ConfusionAccumulator(2)
    acc_b.update(np.array([1, 1, 1, 1]), np.array([0, 0, 1, 1]))
    return acc_a, acc_b


def test_dataset_and_trajectory_averaged_miou_differ():
    acc_a, acc_b = _trajectories()
    np.testing.assert_array_equal(acc_a.matrix, [[4, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(acc_b.matrix, [[0, 2, 0], [0, 2, 0]])
    assert acc_a.mean_iou() == pytest.approx(1.0)
    assert acc_b.mean_iou() == pytest.approx(0.25)
    out = summarize({"A": acc_a, "B": acc_b.matrix}, ["water", "land"])
    # summed [[4, 2], [0, 2]]: IoU0 = 4 / 6, IoU1 = 2 / 4 -> dataset mIoU 7/12
    assert out["dataset_miou"] == pytest.approx(7 / 12)
    assert out["trajectory_averaged_miou"] == pytest.approx(0.625)
    assert out["iou"] == pytest.approx({"water": 2 / 3, "land": 0.5})
    assert out["trajectories"]["A"]["iou"]["land"] is None  # NaN -> null
    assert out["trajectories"]["A"]["frames"] == 2
    assert "frames" not in out["trajectories"]["B"]
    assert out["pixels"] == 8
    assert out["confusion_matrix"] == [[4, 2, 0], [0, 2, 0]]
    json.dumps(out, allow_nan=False)  # strict JSON


def test_trajectory_without_truth_is_left_out_of_the_average():
    acc_a, acc_b = _trajectories()
    empty = ConfusionAccumulator(2)
    out = summarize({"A": acc_a, "B": acc_b, "C": empty}, ["water", "land"])
    assert out["trajectory_averaged_miou"] == pytest.approx(0.625)
    assert out["trajectories"]["C"]["miou"] is None
    assert summarize({}, ["water", "land"])["dataset_miou"] is None


def test_accumulator_merge_and_add_matrix():
    acc_a, acc_b = _trajectories()
    acc_a.merge(acc_b)
    np.testing.assert_array_equal(acc_a.matrix, [[4, 2, 0], [0, 2, 0]])
    assert acc_a.frames == 3
    with pytest.raises(ValueError, match="shape"):
        acc_a.add_matrix(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="classes"):
        summarize({"A": np.zeros((3, 4), int)}, ["water", "land"])


def test_confidence_histogram_coverage_curve_and_reliability_hand_computed():
    from autoseg.metrics import (
        accuracy_at_coverage,
        confidence_histogram,
        confidence_summary,
        coverage_curve,
        reliability,
    )

    conf = np.array([[255, 255, 204, 204], [102, 102, 0, 0]], dtype=np.uint8)
    correct = np.array([[1, 1, 1, 0], [1, 0, 0, 0]], dtype=bool)
    valid = np.ones((2, 4), dtype=bool)
    valid[1, 3] = False  # no ground truth: not counted
    hist = confidence_histogram(conf, correct, valid)
    assert hist.shape == (256, 2) and hist.sum() == 7
    assert hist[255].tolist() == [0, 2] and hist[204].tolist() == [1, 1]
    curve = coverage_curve(hist)
    np.testing.assert_allclose(curve["threshold"], [1.0, 0.8, 0.4, 0.0])
    np.testing.assert_allclose(curve["coverage"], [2 / 7, 4 / 7, 6 / 7, 1.0])
    np.testing.assert_allclose(curve["accuracy"], [1.0, 3 / 4, 4 / 6, 4 / 7])
    # keeping 3 of 7 pixels: both at 255 (right) and half of the two at 204 (one right of two)
    assert accuracy_at_coverage(hist, 3 / 7) == pytest.approx((2 + 0.5) / 3)
    assert accuracy_at_coverage(hist, 1.0) == pytest.approx(4 / 7)
    rel = reliability(hist, bins=5)
    by_lo = {round(b["lo"], 1): b for b in rel["bins"]}
    assert by_lo[0.8]["pixels"] == 4 and by_lo[0.8]["observed"] == pytest.approx(3 / 4)
    assert by_lo[0.8]["predicted"] == pytest.approx((2 * 1.0 + 2 * 0.8) / 4)
    assert by_lo[0.0]["observed"] == 0.0 and by_lo[0.4]["observed"] == 0.5
    expected_ece = (4 * abs(0.9 - 0.75) + 2 * abs(0.4 - 0.5) + 1 * 0.0) / 7
    assert rel["ece"] == pytest.approx(expected_ece)
    summary = confidence_summary(hist)
    assert summary["pixels"] == 7 and summary["accuracy"] == pytest.approx(4 / 7)
    assert len(summary["coverage_curve"]["coverage"]) == 20
    with pytest.raises(ValueError, match="uint8"):
        confidence_histogram(conf.astype(np.int32), correct)
    with pytest.raises(ValueError, match="coverage must"):
        accuracy_at_coverage(hist, 0.0)
