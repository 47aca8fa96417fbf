"""Per-pixel confidence: the estimated probability that a label is right.

Built only from what the pipeline knows about a frame, all vectorised (two Euclidean distance
transforms and array arithmetic per frame):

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
* **the class** itself (land cover products are more reliable for water than for built-up land).

These features go through a logistic model, ``p = 1 / (1 + exp(-w . phi))``, whose weights were
fitted on generated campaigns that no reported result uses (``bench/fit_confidence.py``; the
weights live in ``autoseg/data/confidence.json``). Unknown labels (255) have confidence 0.

Pose sigmas: ``poses.sigma_position_m`` / ``poses.sigma_attitude_deg`` of ``campaign.yaml`` when
given, else :data:`DEFAULT_SIGMA_POSITION_M` and :data:`DEFAULT_SIGMA_ATTITUDE_DEG`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np
from scipy.ndimage import distance_transform_edt

UNKNOWN = 255

DEFAULT_SIGMA_POSITION_M = 1.0
"""Horizontal position 1-sigma where the campaign gives none: a GNSS/INS solution without RTK
(consumer drones log 0.5-2 m; the generated campaigns' EKF-like error is 0.8 m)."""

DEFAULT_SIGMA_ATTITUDE_DEG = 0.5
"""Attitude 1-sigma where the campaign gives none: a MEMS AHRS in flight (0.2-1 deg roll / pitch,
more in yaw; the generated campaigns' error is 0.4 deg roll / pitch, 0.9 deg yaw)."""

FEATURES = ("bias", "z_projected", "z_refined", "agree", "purity", "log_range", "sky")
"""Names of the model's shared features (then one indicator per class id)."""

_MODEL_FILE = "confidence.json"


@dataclass(frozen=True)
class PoseSigmas:
    """Expected pose errors (1-sigma).

    Attributes:
        position_m: horizontal position, metres.
        attitude_deg: attitude (roll, pitch, yaw together), degrees.
    """

    position_m: float = DEFAULT_SIGMA_POSITION_M
    attitude_deg: float = DEFAULT_SIGMA_ATTITUDE_DEG

    def __post_init__(self) -> None:
        if not (self.position_m > 0 and self.attitude_deg > 0):
            raise ValueError(
                f"pose sigmas must be > 0, got position {self.position_m} m, attitude "
                f"{self.attitude_deg} deg; fix poses.sigma_position_m / sigma_attitude_deg"
            )


def pose_sigmas(config) -> PoseSigmas:  # noqa: ANN001 - a CampaignConfig
    """The campaign's pose sigmas (``poses.sigma_*``) with the documented defaults filling gaps."""
    poses = config.poses
    return PoseSigmas(
        poses.sigma_position_m or DEFAULT_SIGMA_POSITION_M,
        poses.sigma_attitude_deg or DEFAULT_SIGMA_ATTITUDE_DEG,
    )


def class_boundaries(labels: np.ndarray, unknown: int = UNKNOWN) -> np.ndarray:
    """Pixels with a 4-neighbour of a different class (unknown counts as a class here).

    A label next to unknown ground is as uncertain as one next to another class: the unknown
    region's true classes are not known either.
    """
    edge = np.zeros(labels.shape, dtype=bool)
    dv = labels[1:] != labels[:-1]
    edge[1:] |= dv
    edge[:-1] |= dv
    dh = labels[:, 1:] != labels[:, :-1]
    edge[:, 1:] |= dh
    edge[:, :-1] |= dh
    return edge


def boundary_distance(labels: np.ndarray) -> np.ndarray:
    """Distance (pixels, float32) of every pixel to the nearest class boundary (inf-free)."""
    edges = class_boundaries(labels)
    if not edges.any():
        return np.full(labels.shape, float(max(labels.shape)), dtype=np.float32)
    try:
        import cv2
    except ImportError:  # scipy's exact transform, about 8x slower
        return distance_transform_edt(~edges).astype(np.float32)
    # OpenCV's exact Euclidean transform (DIST_MASK_PRECISE) of the non-boundary pixels
    return cv2.distanceTransform((~edges).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def expected_pixel_error(
    depth: np.ndarray, focal_px: float, sigmas: PoseSigmas, landcover_m: float = 0.0
) -> np.ndarray:
    """``sigma_px`` of every pixel (see the module docstring); pixels with no range: attitude only."""
    att = np.deg2rad(sigmas.attitude_deg)
    ground2 = sigmas.position_m**2 + (0.5 * landcover_m) ** 2
    depth = np.asarray(depth, dtype=np.float32)
    inv = np.where(depth > 0, 1.0 / np.maximum(depth, 1e-3), 0.0).astype(np.float32)
    return (focal_px * np.sqrt(att * att + ground2 * inv * inv)).astype(np.float32)


@dataclass(frozen=True)
class ConfidenceModel:
    """Weights of the logistic model over :data:`FEATURES` plus one indicator per class id.

    Attributes:
        weights: the shared features' weights, in :data:`FEATURES` order.
        class_weights: ``class id -> weight`` (classes not listed weigh 0).
        source: how the weights were obtained (the fitting command and campaigns).
    """

    weights: tuple[float, ...]
    class_weights: dict[int, float]
    source: str = ""

    def __post_init__(self) -> None:
        if len(self.weights) != len(FEATURES):
            raise ValueError(f"a confidence model needs {len(FEATURES)} weights ({FEATURES})")


#: A model for class sets without fitted weights: confident away from boundaries and on agreement.
PRIOR_MODEL = ConfidenceModel(
    weights=(-0.5, 1.0, 0.5, 1.0, 1.0, 0.0, 1.0),
    class_weights={},
    source="hand-set prior (no fitted weights for this class set)",
)


@cache
def _fitted() -> dict:
    try:
        text = resources.files("autoseg.data").joinpath(_MODEL_FILE).read_text()
    except FileNotFoundError:
        return {}
    return json.loads(text)


def model_for(class_set: str) -> ConfidenceModel:
    """The fitted model of ``class_set`` (``autoseg/data/confidence.json``), else :data:`PRIOR_MODEL`."""
    entry = _fitted().get("models", {}).get(class_set)
    if entry is None:
        return PRIOR_MODEL
    return ConfidenceModel(
        weights=tuple(float(entry["weights"][k]) for k in FEATURES),
        class_weights={int(k): float(v) for k, v in entry.get("class_weights", {}).items()},
        source=str(_fitted().get("source", "")),
    )


def features(
    projected: np.ndarray,
    refined: np.ndarray,
    *,
    regions: np.ndarray,
    depth: np.ndarray,
    purity: np.ndarray | None,
    focal_px: float,
    sigmas: PoseSigmas,
    landcover_m: float = 0.0,
) -> np.ndarray:
    """The shared features of every pixel, float32 ``(len(FEATURES), H, W)``."""
    sigma = expected_pixel_error(depth, focal_px, sigmas, landcover_m)
    z_p = boundary_distance(projected) / sigma
    z_r = boundary_distance(refined) / sigma
    sky = np.asarray(regions) == 1
    pur = np.ones(refined.shape, np.float32) if purity is None else np.nan_to_num(purity, nan=1.0)
    depth = np.asarray(depth, dtype=np.float32)
    log_range = np.where(depth > 0, np.log(np.maximum(depth, 1.0) / 100.0), 0.0)
    return np.stack(
        [
            np.ones(refined.shape, np.float32),
            np.log1p(np.minimum(z_p, 50.0)),
            np.log1p(np.minimum(z_r, 50.0)),
            (refined == projected).astype(np.float32),
            pur.astype(np.float32),
            log_range.astype(np.float32),
            sky.astype(np.float32),
        ]
    ).astype(np.float32)


def probability(
    phi: np.ndarray, refined: np.ndarray, model: ConfidenceModel, unknown: int = UNKNOWN
) -> np.ndarray:
    """The model's probability (float32 ``(H, W)``) from :func:`features`; 0 where unknown."""
    w = np.asarray(model.weights, dtype=np.float32)
    logit = np.tensordot(w, phi, axes=1)
    lut = np.zeros(256, dtype=np.float32)
    for cid, cw in model.class_weights.items():
        lut[cid] = cw
    logit += lut[refined]
    p = 1.0 / (1.0 + np.exp(-logit))
    p[refined == unknown] = 0.0
    return p.astype(np.float32)


def confidence_map(
    projected: np.ndarray,
    refined: np.ndarray,
    *,
    regions: np.ndarray,
    depth: np.ndarray,
    purity: np.ndarray | None,
    focal_px: float,
    sigmas: PoseSigmas,
    model: ConfidenceModel,
    landcover_m: float = 0.0,
) -> np.ndarray:
    """uint8 ``(H, W)`` confidence (probability x 255, rounded) of the refined labels."""
    phi = features(
        projected,
        refined,
        regions=regions,
        depth=depth,
        purity=purity,
        focal_px=focal_px,
        sigmas=sigmas,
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
