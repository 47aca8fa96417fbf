"""The geometric features' inputs: pose sigmas, class boundaries and the expected pixel error.

``z = d / sigma_px``: the distance ``d`` (pixels) of a pixel to the nearest class boundary over the
expected image-space error ``sigma_px = f * sqrt(sigma_att**2 + (sigma_ground / R)**2)`` of a pose
error at range ``R`` (see :mod:`autoseg.confidence`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.ndimage import distance_transform_edt

if TYPE_CHECKING:
    from autoseg.config import CampaignConfig

UNKNOWN = 255

DEFAULT_SIGMA_POSITION_M = 1.0
"""Horizontal position 1-sigma where the campaign gives none: a GNSS/INS solution without RTK
(consumer drones log 0.5-2 m; the generated campaigns' EKF-like error is 0.8 m)."""

DEFAULT_SIGMA_ATTITUDE_DEG = 0.5
"""Attitude 1-sigma where the campaign gives none: a MEMS AHRS in flight (0.2-1 deg roll / pitch,
more in yaw; the generated campaigns' error is 0.4 deg roll / pitch, 0.9 deg yaw)."""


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


def pose_sigmas(config: CampaignConfig) -> PoseSigmas:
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
