"""The per-pixel features of the confidence model (:data:`BASE_FEATURES`) and their stacking."""

from __future__ import annotations

import numpy as np

from autoseg.confidence.agreement import (
    CONTRAST_WINDOWS,
    local_thermal_contrast,
    thermal_agreement,
)
from autoseg.confidence.geometry import PoseSigmas, boundary_distance, expected_pixel_error

LOGISTIC_INPUTS = (
    "z_projected",
    "z_refined",
    "agree",
    "purity",
    "log_range",
    "sky",
    "thermal_posterior",
    "thermal_margin",
)
"""The base features the logistic model (:data:`FEATURES`) uses, in its order."""

FEATURES = (
    "bias",
    *LOGISTIC_INPUTS,
    *(f"thermal_posterior>{k:g}" for k in (-4.0, -2.0, -1.0, -0.3)),
    *(f"thermal_margin>{k:g}" for k in (-1.0, -0.5, 0.0, 0.5, 1.0)),
)
"""Names of the model's shared features (then one indicator per class id). ``name>k`` is the
hinge ``max(0, name - k)``: piecewise-linear terms that let the logistic model bend the two
thermal features (held-out tuning frames, CM-6 ECE 0.048 -> 0.024)."""

BASE_FEATURES = (
    *LOGISTIC_INPUTS,
    *(f"thermal_contrast_{w}" for w in CONTRAST_WINDOWS),
)
"""The per-pixel features themselves (:func:`base_features`), which :class:`TableModel` terms bin:
the logistic model's inputs and the local thermal contrast of each window of
:data:`~autoseg.confidence.agreement.CONTRAST_WINDOWS` (:func:`local_thermal_contrast`)."""

_HINGES = (
    ("thermal_posterior", (-4.0, -2.0, -1.0, -0.3)),
    ("thermal_margin", (-1.0, -0.5, 0.0, 0.5, 1.0)),
)


def base_features(
    projected: np.ndarray,
    refined: np.ndarray,
    *,
    regions: np.ndarray,
    depth: np.ndarray,
    purity: np.ndarray | None,
    focal_px: float,
    sigmas: PoseSigmas,
    thermal: np.ndarray,
    landcover_m: float = 0.0,
) -> dict[str, np.ndarray]:
    """The :data:`BASE_FEATURES` of every pixel: ``name -> float32 (H, W)``.

    ``thermal`` is the raw frame the labels belong to (:func:`thermal_agreement`).
    """
    sigma = expected_pixel_error(depth, focal_px, sigmas, landcover_m)
    z_p = boundary_distance(projected) / sigma
    z_r = boundary_distance(refined) / sigma
    sky = np.asarray(regions) == 1
    pur = np.ones(refined.shape, np.float32) if purity is None else np.nan_to_num(purity, nan=1.0)
    depth = np.asarray(depth, dtype=np.float32)
    log_range = np.where(depth > 0, np.log(np.maximum(depth, 1.0) / 100.0), 0.0)
    t_post, t_margin = thermal_agreement(thermal, refined)
    contrast = local_thermal_contrast(thermal, refined, CONTRAST_WINDOWS)
    return {
        "z_projected": np.log1p(np.minimum(z_p, 50.0)).astype(np.float32),
        "z_refined": np.log1p(np.minimum(z_r, 50.0)).astype(np.float32),
        "agree": (refined == projected).astype(np.float32),
        "purity": pur.astype(np.float32),
        "log_range": log_range.astype(np.float32),
        "sky": sky.astype(np.float32),
        "thermal_posterior": t_post,
        "thermal_margin": t_margin,
        **{f"thermal_contrast_{w}": z for w, z in zip(CONTRAST_WINDOWS, contrast, strict=True)},
    }


def stack_features(base: dict[str, np.ndarray]) -> np.ndarray:
    """The logistic model's :data:`FEATURES` (float32 ``(len(FEATURES), H, W)``) from the base ones."""
    t_post, t_margin = base["thermal_posterior"], base["thermal_margin"]
    return np.stack(
        [
            np.ones(t_post.shape, np.float32),
            *(base[k] for k in LOGISTIC_INPUTS),
            *(np.maximum(t_post - k, 0.0) for k in _HINGES[0][1]),
            *(np.maximum(t_margin - k, 0.0) for k in _HINGES[1][1]),
        ]
    ).astype(np.float32)
