"""Tuning the dense CRF against reference land cover: samples, search space, objective.

The paper tuned ``(w1, w2, theta_alpha, theta_gamma, theta_beta per band)`` by Bayesian
optimisation (Optuna) on NAIP imagery against the Chesapeake Bay Program's 1 m labels, minimising
the boundary loss of Bokhovkin et al. (weighted cross entropy as the alternative). This module is
the library half: it reads **samples** (windows where land cover, imagery and a reference all
exist, on the imagery grid), turns an Optuna trial into :class:`CRFParams` over a log-uniform
:class:`SearchSpace`, and scores parameters (:func:`evaluate`). The study itself (storage, parallel
trials on Dask, MLflow) is composed in ``flows/crf_tuning.py``.

The objective is computed on the arg-max labels for the boundary loss (the boundary F1 the
paper reports) and on the marginals ``Q`` for the weighted cross entropy; both are averaged over
samples weighted by their labelled pixel counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from autoseg.classes import IGNORE, lookup_table, scheme
from autoseg.crf.boundary import boundary_loss, mean_iou, weighted_cross_entropy
from autoseg.crf.dense import CRF_SCHEME, CRFParams, dense_crf, landcover_probabilities
from autoseg.crf.tiles import RasterInputs, Window, read_window

Objective = Literal["boundary", "wce"]
OBJECTIVES: tuple[str, ...] = ("boundary", "wce")


@dataclass(frozen=True)
class Sample:
    """One tuning window: prior probabilities, imagery, reference and origin, on one grid."""

    probs: np.ndarray  # float32 (C, H, W), crf7
    image: np.ndarray  # float32 (B, H, W)
    target: np.ndarray  # int64 (H, W), crf7 index, 255 = ignore
    height: np.ndarray | None
    origin: tuple[int, int]


def sample_windows(shape: tuple[int, int], size: int, count: int, seed: int = 0) -> list[Window]:
    """``count`` non-overlapping ``size``-pixel windows on a grid of ``shape``, chosen by ``seed``.

    Raises:
        ValueError: if fewer than ``count`` windows of that size fit.
    """
    rows, cols = shape
    n_r, n_c = rows // size, cols // size
    if n_r * n_c < count:
        raise ValueError(
            f"only {n_r * n_c} windows of {size} px fit in a {rows} x {cols} raster; ask for fewer "
            "or smaller windows"
        )
    rng = np.random.default_rng(seed)
    picks = rng.choice(n_r * n_c, size=count, replace=False)
    return [Window(int(p // n_c) * size, int(p % n_c) * size, size, size) for p in sorted(picks)]


def read_reference(path: str, imagery: str, window: Window, reference_scheme: str) -> np.ndarray:
    """The reference over ``window`` of the imagery grid, as crf7 indices (255 = ignore)."""
    import rasterio
    from rasterio.enums import Resampling
    from rasterio.vrt import WarpedVRT
    from rasterio.windows import Window as RioWindow

    with rasterio.open(imagery) as img:
        grid = {
            "crs": img.crs,
            "transform": img.transform,
            "height": img.height,
            "width": img.width,
        }
    with rasterio.open(path) as ref:
        nodata = IGNORE if ref.nodata is None else int(ref.nodata)
        with WarpedVRT(ref, resampling=Resampling.nearest, nodata=nodata, **grid) as vrt:
            raw = vrt.read(1, window=RioWindow(window.col, window.row, window.width, window.height))
    lab = np.where(raw == nodata, IGNORE, raw).astype(np.int64)
    mapped = lookup_table(reference_scheme, CRF_SCHEME)[np.clip(lab, 0, 255)].astype(np.int64)
    ids = np.asarray(scheme(CRF_SCHEME).ids)
    index = np.full(256, IGNORE, dtype=np.int64)
    index[ids] = np.arange(ids.size)
    return np.where(lab == IGNORE, IGNORE, index[mapped])


def load_samples(
    inputs: RasterInputs, reference: str, windows: list[Window], reference_scheme: str = CRF_SCHEME
) -> list[Sample]:
    """Read the tuning samples (each window of land cover, imagery, height and reference)."""
    out = []
    for w in windows:
        data = read_window(inputs, w)
        probs, valid = landcover_probabilities(
            data["landcover"],
            inputs.src_scheme,
            confidence=inputs.confidence,
            nodata=data["nodata"],
        )
        target = read_reference(reference, inputs.imagery, w, reference_scheme)
        target = np.where(valid, target, IGNORE)
        if not (target != IGNORE).any():
            raise ValueError(
                f"tuning window {w} has no pixel with both land cover and reference; "
                "choose windows inside both rasters"
            )
        out.append(Sample(probs, data["image"], target, data["height"], (w.row, w.col)))
    return out


@dataclass(frozen=True)
class SearchSpace:
    """Log-uniform ranges of the tuned parameters (bandwidths in pixels / band units)."""

    w1: tuple[float, float] = (0.1, 100.0)
    w2: tuple[float, float] = (0.01, 100.0)
    theta_alpha: tuple[float, float] = (1.0, 300.0)
    theta_gamma: tuple[float, float] = (1.0, 200.0)
    theta_beta: tuple[float, float] = (0.1, 200.0)
    theta_height: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("w1", "w2", "theta_alpha", "theta_gamma", "theta_beta", "theta_height"):
            r = getattr(self, name)
            if r is not None and not 0 < r[0] < r[1]:
                raise ValueError(f"search range {name} must be 0 < low < high; got {r}")


def suggest(
    trial: Any,
    num_bands: int,
    space: SearchSpace = SearchSpace(),
    iterations: int = 5,
    bands: tuple[str, ...] = (),
) -> CRFParams:
    """Draw :class:`CRFParams` from an Optuna ``trial`` over ``space``."""

    def f(name: str, r: tuple[float, float]) -> float:
        return float(trial.suggest_float(name, r[0], r[1], log=True))

    return CRFParams(
        w1=f("w1", space.w1),
        w2=f("w2", space.w2),
        theta_alpha=f("theta_alpha", space.theta_alpha),
        theta_gamma=f("theta_gamma", space.theta_gamma),
        theta_beta=tuple(f(f"theta_beta_{b}", space.theta_beta) for b in range(num_bands)),
        theta_height=None if space.theta_height is None else f("theta_height", space.theta_height),
        iterations=iterations,
        name="tuned",
        bands=bands,
    )


def trial_values(params: CRFParams) -> dict[str, float]:
    """``params`` as Optuna trial values (for ``study.enqueue_trial``: start from a preset)."""
    v = {
        "w1": params.w1,
        "w2": params.w2,
        "theta_alpha": params.theta_alpha,
        "theta_gamma": params.theta_gamma,
    }
    v.update({f"theta_beta_{b}": t for b, t in enumerate(params.theta_beta)})
    if params.theta_height is not None:
        v["theta_height"] = params.theta_height
    return v


def clamp_to_space(params: CRFParams, space: SearchSpace) -> CRFParams:
    """``params`` with every value clipped into ``space`` (so a preset can seed a study)."""

    def c(v: float, r: tuple[float, float]) -> float:
        return float(min(max(v, r[0]), r[1]))

    return params.with_values(
        w1=c(params.w1, space.w1),
        w2=c(params.w2, space.w2),
        theta_alpha=c(params.theta_alpha, space.theta_alpha),
        theta_gamma=c(params.theta_gamma, space.theta_gamma),
        theta_beta=tuple(c(t, space.theta_beta) for t in params.theta_beta),
    )


def _scores(q: np.ndarray, target: np.ndarray) -> dict[str, float]:
    c = q.shape[0]
    lab = np.argmax(q, axis=0)
    return {
        "boundary_loss": boundary_loss(lab, target, c),
        "miou": mean_iou(lab, target, c),
        "wce": weighted_cross_entropy(q, target),
    }


def _average(rows: list[dict[str, float]], weights: list[int]) -> dict[str, float]:
    w = np.asarray(weights, dtype=np.float64)
    return {k: float(np.average([r[k] for r in rows], weights=w)) for k in rows[0]}


def evaluate(
    params: CRFParams | None, samples: list[Sample], objective: Objective = "boundary"
) -> dict[str, float]:
    """Score ``params`` on ``samples`` (``None``: the unrefined land cover, the "none" row).

    Returns:
        ``{"loss", "boundary_loss", "miou", "wce"}``: ``loss`` is the chosen objective.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose one of {OBJECTIVES}")
    if not samples:
        raise ValueError("no tuning samples")
    rows, weights = [], []
    for s in samples:
        if params is None:
            q = s.probs
        else:
            q = dense_crf(s.probs, s.image, params, height=s.height, origin=s.origin)
        rows.append(_scores(q, s.target))
        weights.append(int((s.target != IGNORE).sum()))
    out = _average(rows, weights)
    out["loss"] = out["boundary_loss" if objective == "boundary" else "wce"]
    return out


# --------------------------------------------------------------- the frame refiner's parameters


@dataclass(frozen=True)
class FrameSample:
    """One frame for tuning the ``crf`` frame refiner: what it sees and what it should give.

    Attributes:
        image: uint8 ``(H, W)`` preprocessed thermal frame.
        projected: uint8 ``(H, W)`` projected labels (class-set ids, 255 unknown).
        truth: uint8 ``(H, W)`` ground truth in the same class set (255 ignore).
    """

    image: np.ndarray
    projected: np.ndarray
    truth: np.ndarray


@dataclass(frozen=True)
class FrameSearchSpace:
    """Ranges of the frame refiner's tuned values (log-uniform except the confidences).

    The unary's confidences are drawn as ``max_confidence`` and ``min_confidence / max_confidence``
    so that every draw is valid (``min <= max``).
    """

    w1: tuple[float, float] = (0.1, 300.0)
    w2: tuple[float, float] = (0.01, 30.0)
    theta_alpha: tuple[float, float] = (1.0, 120.0)
    theta_gamma: tuple[float, float] = (0.5, 20.0)
    theta_beta: tuple[float, float] = (0.5, 120.0)
    max_confidence: tuple[float, float] = (0.35, 0.98)
    min_ratio: tuple[float, float] = (0.3, 1.0)
    boundary_width: tuple[float, float] = (0.5, 30.0)


def suggest_frame_refiner(
    trial: Any, space: FrameSearchSpace = FrameSearchSpace(), iterations: int = 5
) -> dict[str, Any]:
    """Draw the frame refiner's settings from an Optuna ``trial``.

    Returns:
        keyword arguments of :class:`autoseg.refine.crf.CRFRefiner` (``params``,
        ``min_confidence``, ``max_confidence``, ``boundary_width``).
    """

    def f(name: str, r: tuple[float, float], log: bool = True) -> float:
        return float(trial.suggest_float(name, r[0], r[1], log=log))

    params = CRFParams(
        w1=f("w1", space.w1),
        w2=f("w2", space.w2),
        theta_alpha=f("theta_alpha", space.theta_alpha),
        theta_gamma=f("theta_gamma", space.theta_gamma),
        theta_beta=(f("theta_beta_0", space.theta_beta),),
        iterations=iterations,
        name="thermal-frame",
        bands=("thermal",),
    )
    c_max = f("max_confidence", space.max_confidence, log=False)
    ratio = f("min_ratio", space.min_ratio, log=False)
    return {
        "params": params,
        "max_confidence": c_max,
        "min_confidence": c_max * ratio,
        "boundary_width": f("boundary_width", space.boundary_width),
    }


def frame_trial_values(
    params: CRFParams, min_confidence: float, max_confidence: float, boundary_width: float
) -> dict[str, float]:
    """Frame refiner settings as Optuna trial values (to enqueue the current preset first)."""
    return {
        "w1": params.w1,
        "w2": params.w2,
        "theta_alpha": params.theta_alpha,
        "theta_gamma": params.theta_gamma,
        "theta_beta_0": params.theta_beta[0],
        "max_confidence": max_confidence,
        "min_ratio": min_confidence / max_confidence,
        "boundary_width": boundary_width,
    }


def evaluate_frames(
    refiner: Any | None, samples: list[FrameSample], num_classes: int
) -> dict[str, float]:
    """Score a frame refiner (``None``: the projection itself) on ``samples``.

    Returns:
        ``{"loss", "boundary_loss", "miou"}``: ``boundary_loss`` is the mean over frames
        (weighted by labelled pixels) of the boundary loss against the truth, ``loss`` equals it;
        ``miou`` is the dataset mIoU of the summed confusion matrix, computed as the pipeline
        does (:class:`autoseg.metrics.ConfusionAccumulator`).
    """
    if not samples:
        raise ValueError("no frame samples")
    from autoseg.metrics import ConfusionAccumulator

    losses, weights = [], []
    acc = ConfusionAccumulator(num_classes)
    for s in samples:
        pred = s.projected if refiner is None else refiner.refine(s.image, s.projected)
        losses.append(boundary_loss(pred, s.truth, num_classes))
        weights.append(int((s.truth != IGNORE).sum()))
        acc.update(pred, s.truth)
    loss = float(np.average(losses, weights=np.asarray(weights, np.float64)))
    return {"loss": loss, "boundary_loss": loss, "miou": acc.mean_iou()}
