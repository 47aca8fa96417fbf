"""Per-pixel confidence: the estimated probability that a label is right.

Built only from what the pipeline knows about a frame, all vectorised (two Euclidean distance
transforms, histograms, box filters on a block grid and array arithmetic per frame). The package:
:mod:`~autoseg.confidence.geometry` (pose sigmas, boundaries, the expected pixel error),
:mod:`~autoseg.confidence.agreement` (the thermal evidence), :mod:`~autoseg.confidence.features`
(the per-pixel features), :mod:`~autoseg.confidence.models` (the models and the model file); this
module makes the maps. The features:

* **boundary distance over the expected pose error.** A pose error moves every projected class
  boundary in the image. The expected image-space error of a pixel at range ``R`` (metres along
  the optical axis) is ``sigma_px = f * sqrt(sigma_att**2 + (sigma_ground / R)**2)``, with ``f``
  the focal length in pixels, ``sigma_att`` the attitude sigma (radians), and ``sigma_ground**2 =
  sigma_pos**2 + (res / 2)**2`` the position sigma plus half a land cover pixel (the raster's own
  boundary uncertainty). ``z = d / sigma_px``, with ``d`` the distance (pixels) to the nearest
  class boundary, is the boundary distance in units of the expected error; it is measured on the
  projected labels and on the final labels;
* **agreement** of the projected and the refined label;
* **purity** of the vote the label came from (:func:`autoseg.refine.base.vote_with_purity`;
  refiners that do not vote count as pure);
* **range** to the ground (far pixels see small, coarse land cover cells); sky has none;
* **the class** itself (land cover products are more reliable for water than for built-up land);
* **thermal agreement**: how typical the pixel's thermal value is of its label's class *in this
  frame*. Class-conditional histograms of the raw thermal values are estimated from the frame's
  own labels (:func:`thermal_agreement`: 64 bins between the 0.5th and 99.5th percentile,
  smoothed by one bin); a label whose thermal value is far more typical of another class that the
  frame's labels also carry (a road the 10 m land cover calls grass, a roof it calls ground) is
  suspect. Two features: the log posterior of the label's class given the bin (class frequencies
  included) and the log-likelihood margin of the label's class over the best other class. The
  histograms are robust to the label errors they detect as long as most pixels of a class are
  right (a wrong class's pixels are a minority of its histogram and add little to its density
  elsewhere). Raw frames, not the CLAHE-preprocessed ones: CLAHE changes a class's values from
  tile to tile;
* **local thermal contrast** (:func:`local_thermal_contrast`): the pixel's thermal value against
  the mean and spread of its label's pixels in a 31 and a 63 pixel window around it. A roof or a
  road inside a mapped lawn is typical of nothing in the frame-wide histograms when the lawn's
  histogram is broad, but it stands out of the lawn right around it (held-out tuning frames, CM-6
  crf kept-pixel accuracy at 80 % coverage 0.916 -> 0.921).

The shipped model (:class:`TableModel`, ``"kind": "tables"`` in ``autoseg/data/confidence.json``)
is additive in the logit: ``p = 1 / (1 + exp(-(b + sum_k T_k[c, bin_k])))``, one piecewise-constant
lookup table ``T_k`` per feature (or pair of features) and per class ``c`` of the label, over
uniform bins of the feature (values outside the fitted range fall into the end bins). It is
evaluated with one affine map, clip and gather per term (no per-pixel loop), and fitted by block
Newton steps with a smoothness penalty along the bins on generated campaigns that no reported
result uses (``bench/fit_confidence.py``). The earlier logistic model over :data:`FEATURES`
(:class:`ConfidenceModel`, ``p = 1 / (1 + exp(-w . phi))``, a model file without ``kind``) still
loads. Unknown labels (255) have confidence 0.

Pose sigmas: ``poses.sigma_position_m`` / ``poses.sigma_attitude_deg`` of ``campaign.yaml`` when
given, else :data:`DEFAULT_SIGMA_POSITION_M` and :data:`DEFAULT_SIGMA_ATTITUDE_DEG`.
"""

from __future__ import annotations

import numpy as np

from autoseg.confidence.agreement import THERMAL_BINS, local_thermal_contrast, thermal_agreement
from autoseg.confidence.features import (
    BASE_FEATURES,
    FEATURES,
    LOGISTIC_INPUTS,
    base_features,
    stack_features,
)
from autoseg.confidence.geometry import (
    DEFAULT_SIGMA_ATTITUDE_DEG,
    DEFAULT_SIGMA_POSITION_M,
    UNKNOWN,
    PoseSigmas,
    boundary_distance,
    class_boundaries,
    expected_pixel_error,
    pose_sigmas,
)
from autoseg.confidence.models import (
    PRIOR_MODEL,
    Axis,
    ConfidenceModel,
    Model,
    TableModel,
    TableTerm,
    model_for,
    model_from_entry,
    probability,
)

__all__ = [
    "BASE_FEATURES",
    "DEFAULT_SIGMA_ATTITUDE_DEG",
    "DEFAULT_SIGMA_POSITION_M",
    "FEATURES",
    "LOGISTIC_INPUTS",
    "PRIOR_MODEL",
    "THERMAL_BINS",
    "UNKNOWN",
    "Axis",
    "ConfidenceModel",
    "Model",
    "PoseSigmas",
    "TableModel",
    "TableTerm",
    "base_features",
    "boundary_distance",
    "class_boundaries",
    "confidence_map",
    "expected_pixel_error",
    "ignore_below",
    "local_thermal_contrast",
    "model_for",
    "model_from_entry",
    "pose_sigmas",
    "probability",
    "stack_features",
    "thermal_agreement",
    "to_uint8",
]


def confidence_map(
    projected: np.ndarray,
    refined: np.ndarray,
    *,
    regions: np.ndarray,
    depth: np.ndarray,
    purity: np.ndarray | None,
    focal_px: float,
    sigmas: PoseSigmas,
    model: Model,
    thermal: np.ndarray,
    landcover_m: float = 0.0,
) -> np.ndarray:
    """uint8 ``(H, W)`` confidence (probability x 255, rounded) of the refined labels.

    ``thermal`` is the raw frame (:func:`thermal_agreement`); the other arguments as
    :func:`base_features`.
    """
    phi = base_features(
        projected,
        refined,
        regions=regions,
        depth=depth,
        purity=purity,
        focal_px=focal_px,
        sigmas=sigmas,
        thermal=thermal,
        landcover_m=landcover_m,
    )
    return to_uint8(probability(phi, refined, model))


def to_uint8(p: np.ndarray) -> np.ndarray:
    """A probability map as uint8 0-255."""
    return np.rint(np.clip(p, 0.0, 1.0) * 255.0).astype(np.uint8)


def ignore_below(labels: np.ndarray, confidence: np.ndarray, threshold: float) -> np.ndarray:
    """``labels`` with 255 where the uint8 ``confidence`` is below ``threshold`` (a probability).

    Raises:
        ValueError: ``threshold`` outside [0, 1].
    """
    if not 0.0 <= threshold <= 1.0:
        raise ValueError(
            f"--ignore-below takes a probability in [0, 1] (e.g. 0.6), got {threshold}"
        )
    out = labels.copy()
    out[confidence < threshold * 255.0] = UNKNOWN
    return out
