import numpy as np
import optuna
import pytest

from autoseg.crf.tune import (
    FrameSample,
    FrameSearchSpace,
    evaluate_frames,
    frame_trial_values,
    suggest_frame_refiner,
)
from autoseg.refine.crf import CRFRefiner


class Shift:
    """A 'refiner' that moves the labels one pixel right (to test the scoring)."""

    def refine(self, image, projected):
        out = np.roll(projected, 1, axis=1)
        out[:, 0] = projected[:, 0]
        return out


def stripes():
    truth = np.zeros((32, 32), np.uint8)
    truth[:, 16:] = 1
    proj = np.roll(truth, 3, axis=1)
    proj[:, :3] = 0
    return FrameSample(np.zeros((32, 32), np.uint8), proj, truth)


def test_evaluate_frames_hand_computed():
    s = stripes()
    exact = FrameSample(s.image, s.truth.copy(), s.truth)
    r = evaluate_frames(None, [exact], 2)
    assert r["boundary_loss"] == 0.0 and r["miou"] == 1.0 and r["loss"] == r["boundary_loss"]
    # the one edge moved by 3 px, beyond the 2 px tolerance: no boundary pixel matches, loss 1
    r = evaluate_frames(None, [s], 2)
    assert r["boundary_loss"] == pytest.approx(1.0)
    # IoU: class 0 = 16/19, class 1 = 13/16
    assert r["miou"] == pytest.approx((16 / 19 + 13 / 16) / 2)
    # the refiner is applied: one more pixel of shift
    r = evaluate_frames(Shift(), [s], 2)
    assert r["miou"] == pytest.approx((16 / 20 + 12 / 16) / 2)
    # a 2 px shift is within the tolerance: free for the boundary loss, not for the mIoU
    two = FrameSample(s.image, np.roll(s.truth, 2, axis=1), s.truth)
    two.projected[:, :2] = 0
    r = evaluate_frames(None, [two, exact], 2)
    assert r["boundary_loss"] == 0.0 and r["miou"] == pytest.approx((32 / 34 + 30 / 32) / 2)
    # unknown predictions count against their true class (as in the pipeline's metrics)
    u = FrameSample(
        s.image, np.where(np.arange(32)[None] < 8, 255, s.truth).astype(np.uint8), s.truth
    )
    assert evaluate_frames(None, [u], 2)["miou"] == pytest.approx((8 / 16 + 1.0) / 2)
    with pytest.raises(ValueError, match="no frame samples"):
        evaluate_frames(None, [], 2)


def test_suggest_frame_refiner_builds_a_valid_refiner_and_round_trips():
    space = FrameSearchSpace()
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(20):
        kw = suggest_frame_refiner(study.ask(), space)
        r = CRFRefiner(**kw)  # validates min <= max < 1, width > 0, one band
        assert space.max_confidence[0] <= r.max_confidence <= space.max_confidence[1]
        assert r.min_confidence <= r.max_confidence and r.params.num_bands == 1
    start = CRFRefiner()
    values = frame_trial_values(
        start.params, start.min_confidence, start.max_confidence, start.boundary_width
    )
    kw = suggest_frame_refiner(optuna.trial.FixedTrial(values))
    assert kw["params"].theta_beta == start.params.theta_beta
    assert kw["min_confidence"] == pytest.approx(start.min_confidence)
    assert kw["boundary_width"] == start.boundary_width
