"""Confusion matrices, IoU and the mIoUs on hand-computed cases (autoseg/metrics.py)."""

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
