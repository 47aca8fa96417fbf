"""The training loop: AdamW, poly or cosine schedule, cross entropy ignoring 255, best checkpoint.

:func:`train` trains on the ``train`` split, scores the ``val`` split after every epoch (mIoU of
its summed confusion matrix, :mod:`autoseg.metrics`) and keeps the best epoch's weights as
``OUT/best.safetensors`` (without a val split: the last epoch's); then it scores the ``test``
split with the best weights for every class set the training set maps to (``cm6`` -> ``cm5``,
``cm3`` through :func:`autoseg.classes.lookup_table`), against the majority-class baseline (the
training labels' most frequent class everywhere). It writes ``OUT/history.json`` (one record per
epoch), ``OUT/curves.png`` and ``OUT/metrics.json``.

A run is deterministic for a seed on a device (torch's deterministic algorithms, seeded shuffling
and augmentation; CPU runs repeat bit for bit).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F  # noqa: N812

from autoseg import classes
from autoseg.train.dataset import (
    Augment,
    Sample,
    SegmentationDataset,
    TrainingData,
)
from autoseg.train.model import (
    ModelSpec,
    SegmentationModel,
    load_weights,
    save_checkpoint,
)
from autoseg.train.scoring import (
    _autocast,
    evaluate,
    majority_baseline,
    mappable_sets,
    predict_labels,
    predict_logits,
    scores,
)

SCHEDULES = ("poly", "cosine")
BEST = "best.safetensors"


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (all recorded in ``metrics.json`` and MLflow's parameters)."""

    epochs: int = 30
    batch_size: int = 8
    lr: float = 2e-3
    weight_decay: float = 0.01
    schedule: str = "poly"
    warmup_epochs: int = 1
    crop: tuple[int, int] | None = (256, 256)
    scale: tuple[float, float] = (0.75, 1.25)
    hflip: bool = True
    vflip: bool = False
    head_channels: int = 64
    seed: int = 0
    device: str = "auto"
    amp: bool = True
    """Mixed precision (bfloat16 autocast) on CUDA; CPU runs in float32."""
    workers: int = 0

    def augment(self) -> Augment:
        """The training augmentation."""
        return Augment(crop=self.crop, scale=self.scale, hflip=self.hflip, vflip=self.vflip)


@dataclass
class EpochRecord:
    """One epoch: mean training loss, validation mIoU (NaN without val), learning rate, time."""

    epoch: int
    train_loss: float
    val_miou: float
    lr: float
    seconds: float


@dataclass
class TrainResult:
    """What :func:`train` returns (and writes to ``metrics.json``)."""

    out_dir: Path
    checkpoint: Path
    best_epoch: int
    best_val_miou: float
    history: list[EpochRecord]
    test: dict[str, Any]
    baseline: dict[str, Any]
    data: dict[str, Any]
    config: dict[str, Any]
    device: str
    seconds: float
    weights: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready (NaN -> None)."""
        return _clean(
            {
                "checkpoint": str(self.checkpoint),
                "best_epoch": self.best_epoch,
                "best_val_miou": self.best_val_miou,
                "history": [asdict(h) for h in self.history],
                "test": self.test,
                "majority_baseline": self.baseline,
                "data": self.data,
                "config": self.config,
                "device": self.device,
                "seconds": self.seconds,
                "weights": self.weights,
            }
        )


def _clean(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def resolve_device(name: str) -> torch.device:
    """``auto``: CUDA when available, else CPU; otherwise the named device (checked)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device is available here; use --device cpu")
    return device


def seed_everything(seed: int) -> None:
    """Seed torch and use deterministic algorithms (warn where one has none)."""
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True, warn_only=True)
    if torch.backends.cudnn.is_available():  # type: ignore[no-untyped-call]
        torch.backends.cudnn.benchmark = False


def lr_factor(step: int, total: int, warmup: int, schedule: str) -> float:
    """The learning-rate multiplier at ``step`` of ``total``: linear warmup, then poly or cosine."""
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
    if warmup and step < warmup:
        return (step + 1) / warmup
    t = (step - warmup) / max(1, total - warmup)
    if schedule == "poly":
        return float((1.0 - min(t, 1.0)) ** 0.9)
    return 0.5 * (1.0 + math.cos(math.pi * min(t, 1.0)))


@torch.no_grad()
def recalibrate_batchnorm(
    model: SegmentationModel,
    loader: torch.utils.data.DataLoader[Any],
    device: torch.device,
    batches: int = 8,
) -> None:
    """Recompute BatchNorm running statistics as plain averages over up to ``batches`` batches.

    A short training leaves the running statistics (momentum 0.1) far from the weights' own;
    evaluating with them scores a different network. Called before every evaluation and save.
    """
    norms = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    momenta = [m.momentum for m in norms]
    for m in norms:
        m.reset_running_stats()
        m.momentum = None  # cumulative average
    was_training = model.training
    model.train()
    for i, (x, _) in enumerate(loader):
        if i >= batches:
            break
        model(x.to(device))
    for m, momentum in zip(norms, momenta, strict=True):
        m.momentum = momentum
    model.train(was_training)


def _loader(ds: SegmentationDataset, config: TrainConfig) -> torch.utils.data.DataLoader[Any]:
    gen = torch.Generator().manual_seed(config.seed)
    return torch.utils.data.DataLoader(
        ds,
        batch_size=min(config.batch_size, max(1, len(ds))),
        shuffle=True,
        drop_last=len(ds) > config.batch_size,
        generator=gen,
        num_workers=config.workers,
    )


def _check_crop(config: TrainConfig) -> None:
    if config.crop is not None and any(c % 32 for c in config.crop):
        raise ValueError(f"crop sides must be multiples of 32, got {config.crop}")


def train(  # noqa: C901 (the loop: epochs, validation, checkpoint, test; read top to bottom)
    data: TrainingData,
    out_dir: str | Path,
    config: TrainConfig | None = None,
    *,
    weights: str | Path | None = None,
    on_epoch: Callable[[EpochRecord], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> TrainResult:
    """Train a segmenter on ``data`` and score it (see the module docstring).

    Args:
        data: the split dataset (:func:`autoseg.train.dataset.load_training_data`).
        out_dir: where the checkpoint, history, curves and metrics go (created).
        config: the settings (default :class:`TrainConfig`).
        weights: a checkpoint to start from (:func:`autoseg.train.model.load_weights`).
        on_epoch: called after every epoch (the MLflow task logs the curves with it).
        log: progress lines (default: none).

    Returns:
        The :class:`TrainResult` (also written to ``OUT/metrics.json``).
    """
    from autoseg.outputs import write_json

    config = config or TrainConfig()
    _check_crop(config)
    say = log or (lambda _msg: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    seed_everything(config.seed)
    device = resolve_device(config.device)
    spec = ModelSpec(
        class_set=data.class_set,
        num_classes=classes.scheme(data.class_set).num_classes,
        head_channels=config.head_channels,
    )
    model = SegmentationModel(spec).to(device)
    loaded: dict[str, Any] = {}
    if weights is not None:
        loaded = {"path": str(weights), **load_weights(model, weights)}
        model.to(device)
        say(f"weights {weights}: {loaded['loaded']} tensors loaded")
    train_ds = SegmentationDataset(data.splits["train"], config.augment(), seed=config.seed)
    val_ds = SegmentationDataset(data.splits["val"])
    test_ds = SegmentationDataset(data.splits["test"])
    loader = _loader(train_ds, config)
    opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    steps = config.epochs * len(loader)
    warmup = config.warmup_epochs * len(loader)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: lr_factor(s, steps, warmup, config.schedule)
    )
    history: list[EpochRecord] = []
    best_epoch, best_val = -1, -math.inf
    ckpt = out / BEST
    extra = {"labels": data.labels, "dataset": str(data.root)}
    for epoch in range(config.epochs):
        t0 = time.perf_counter()
        train_ds.set_epoch(epoch)
        model.train()
        losses = []
        for x, y in loader:
            x, y = x.to(device), y.to(device)
            with _autocast(device, config.amp):
                logits = model(x)
            loss = F.cross_entropy(logits.float(), y, ignore_index=classes.IGNORE)
            opt.zero_grad(set_to_none=True)
            if torch.isfinite(loss):
                loss.backward()  # type: ignore[no-untyped-call]
                opt.step()
                losses.append(float(loss.detach()))
            sched.step()
        recalibrate_batchnorm(model, loader, device)
        val = math.nan
        if len(val_ds):
            val = evaluate(
                model, val_ds, data.class_set, device, amp=config.amp, targets=[data.class_set]
            )[data.class_set].mean_iou()
        rec = EpochRecord(
            epoch=epoch + 1,
            train_loss=float(np.mean(losses)) if losses else math.nan,
            val_miou=val,
            lr=float(opt.param_groups[0]["lr"]),
            seconds=time.perf_counter() - t0,
        )
        history.append(rec)
        improved = (not len(val_ds)) or (math.isfinite(val) and val > best_val)
        if improved:
            best_epoch, best_val = rec.epoch, val
            save_checkpoint(ckpt, model, epoch=rec.epoch, val_miou=val, **extra)
        say(
            f"epoch {rec.epoch}/{config.epochs}: loss {rec.train_loss:.4f}, val mIoU "
            f"{val:.4f}, lr {rec.lr:.2e}, {rec.seconds:.1f} s" + (" (best)" if improved else "")
        )
        if on_epoch is not None:
            on_epoch(rec)
        write_json(out / "history.json", _clean([asdict(h) for h in history]))
    from autoseg.train.model import load_checkpoint

    best = load_checkpoint(ckpt, map_location=str(device))
    test = (
        scores(evaluate(best, test_ds, data.class_set, device, amp=config.amp))
        if len(test_ds)
        else {}
    )
    baseline = majority_baseline(train_ds, test_ds, data.class_set) if len(test_ds) else {}
    cfg = asdict(config)
    result = TrainResult(
        out_dir=out,
        checkpoint=ckpt,
        best_epoch=best_epoch,
        best_val_miou=best_val if math.isfinite(best_val) else math.nan,
        history=history,
        test=test,
        baseline=baseline,
        data=data.describe(),
        config=cfg,
        device=str(device)
        + (f" ({torch.cuda.get_device_name(device)})" if device.type == "cuda" else ""),
        seconds=time.perf_counter() - start,
        weights=loaded,
    )
    write_json(out / "metrics.json", result.to_json())
    plot_curves(history, out / "curves.png")
    return result


def plot_curves(history: Sequence[EpochRecord], path: Path) -> Path:
    """Training loss and validation mIoU per epoch, one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [h.epoch for h in history]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(epochs, [h.train_loss for h in history], "o-", color="tab:blue", label="train loss")
    ax.set_xlabel("epoch")
    ax.set_ylabel("train loss", color="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(epochs, [h.val_miou for h in history], "s-", color="tab:green", label="val mIoU")
    ax2.set_ylabel("val mIoU", color="tab:green")
    ax2.set_ylim(0, 1)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


__all__ = [
    "BEST",
    "EpochRecord",
    "Sample",
    "TrainConfig",
    "TrainResult",
    "evaluate",
    "majority_baseline",
    "mappable_sets",
    "predict_labels",
    "predict_logits",
    "scores",
    "train",
]
