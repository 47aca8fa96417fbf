from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from autoseg.train.dataset import load_training_data
from autoseg.train.loop import TrainConfig, lr_factor, mappable_sets, train


def test_schedules_warm_up_then_decay_to_zero():
    poly = [lr_factor(s, 100, 10, "poly") for s in range(101)]
    cos = [lr_factor(s, 100, 10, "cosine") for s in range(101)]
    assert poly[0] == pytest.approx(0.1) and poly[9] == pytest.approx(1.0)
    assert cos[10] == pytest.approx(1.0) and cos[55] == pytest.approx(0.5)
    assert poly[100] == 0.0 and cos[100] == pytest.approx(0.0)
    assert all(a >= b for a, b in zip(poly[10:], poly[11:], strict=False))
    with pytest.raises(ValueError, match="schedule"):
        lr_factor(0, 10, 0, "step")


def test_class_sets_a_training_set_is_scored_in():
    assert mappable_sets("cm6") == ["cm6", "cm5", "cm3"]
    assert mappable_sets("cm3") == ["cm3"]


def _tiny_config(**kw):
    base = dict(epochs=1, batch_size=2, crop=(64, 64), head_channels=8, warmup_epochs=0, seed=7)
    return TrainConfig(**(base | kw))


def test_the_same_seed_trains_the_same_weights(fake_run, tmp_path):
    out, _ = fake_run
    data = load_training_data(out, named={"test": ["t03_town_fields"], "val": ["t02_across_river"]})
    data.splits["train"][:] = data.splits["train"][:2]  # two frames: one step
    data.splits["val"][:] = data.splits["val"][:1]
    data.splits["test"][:] = data.splits["test"][:1]
    a = train(data, tmp_path / "a", _tiny_config())
    # the repeats train on the same frames and score nothing (scoring changes no weight)
    bare = replace(data, splits={**data.splits, "val": [], "test": []})
    b = train(bare, tmp_path / "b", _tiny_config())
    assert a.history[0].train_loss == b.history[0].train_loss
    wa, wb = load_file(a.checkpoint), load_file(b.checkpoint)
    assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
    c = train(bare, tmp_path / "c", _tiny_config(seed=8))
    assert c.history[0].train_loss != a.history[0].train_loss
    written = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert written["best_epoch"] == 1 and set(written["test"]) == {"cm6", "cm5", "cm3"}
    assert written["data"]["trajectories"]["val"] == ["t02_across_river"]
    assert math.isfinite(written["best_val_miou"])
    assert (tmp_path / "a" / "curves.png").stat().st_size > 0
    assert len(json.loads((tmp_path / "a" / "history.json").read_text())) == 1


@pytest.mark.slow
def test_a_short_training_beats_the_majority_class_on_the_held_out_flight(three_flights, tmp_path):
    """Train on two generated flights' ground truth, test on the third (CPU: 2 min user time)."""
    data = load_training_data(three_flights, labels="truth", named={"test": ["t03_town_fields"]})
    assert data.trajectories("train") == ["t01_along_river", "t02_across_river"]
    config = TrainConfig(
        epochs=5, batch_size=6, crop=(96, 128), lr=3e-3, head_channels=32, warmup_epochs=0
    )
    result = train(data, tmp_path / "run", config)
    losses = [h.train_loss for h in result.history]
    assert losses[-1] < losses[0]
    model, base = result.test["cm6"]["miou"], result.baseline["cm6"]["miou"]
    print(
        f"held-out t03 CM-6 mIoU {model:.3f}, majority class ({result.baseline['class']}) {base:.3f}"
    )
    assert model > base  # here (2 loaded cores): 0.102 against 0.065
    assert result.test["cm6"]["frames"] == 6
    ious = np.array([v for v in result.test["cm6"]["iou"].values() if v == v])
    assert (ious > 0.05).sum() >= 2  # more than one class is found
