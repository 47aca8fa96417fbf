"""The ``crf`` frame refiner: a dense CRF in the image domain, conditioned on the thermal frame.

A :class:`autoseg.refine.registry.LabelRefiner` (``refine(image, projected) -> labels``): it needs
the projected labels themselves, not only segments, so it is not a mask generator.

* **Unary** from the projected labels: each pixel's projected class gets a confidence that falls
  near projected class boundaries, where a pose error misplaces labels, and rises away from them::

      c(d) = c_min + (c_max - c_min) * (1 - exp(-d / width))

  with ``d`` the Euclidean distance (pixels) to the nearest boundary between two known projected
  classes; the other classes share ``1 - c``. Unknown pixels (255) get a uniform unary and stay
  255 in the output (the refiner never guesses a class the projection did not give).
* **Pairwise**: the generalised kernel of :mod:`autoseg.crf.dense` with one band, the
  preprocessed 8-bit thermal frame, so the bilateral kernel snaps misplaced boundaries onto
  thermal edges. Parameters come from a preset (default ``thermal-frame``) or are given.

The output has the projected labels' class ids (whatever class set they are in), including
``sky``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from autoseg.crf.dense import CRFParams, dense_crf, load_preset
from autoseg.refine.registry import register

UNKNOWN = 255

#: The unary's settings where neither the caller nor the preset's ``refiner:`` block gives them.
UNARY_DEFAULTS: dict[str, float] = {
    "min_confidence": 0.4,
    "max_confidence": 0.9,
    "boundary_width": 8.0,
}


def class_boundaries(labels: np.ndarray, unknown: int = UNKNOWN) -> np.ndarray:
    """Pixels with a 4-neighbour of a different known class (unknown pixels make no boundary)."""
    known = labels != unknown
    edge = np.zeros(labels.shape, dtype=bool)
    for axis in (0, 1):
        a = np.swapaxes(labels, 0, axis)
        k = np.swapaxes(known, 0, axis)
        diff = (a[1:] != a[:-1]) & k[1:] & k[:-1]
        e = np.swapaxes(edge, 0, axis)
        e[1:] |= diff
        e[:-1] |= diff
    return edge


def boundary_confidence(
    labels: np.ndarray,
    *,
    min_confidence: float,
    max_confidence: float,
    width: float,
    unknown: int = UNKNOWN,
) -> np.ndarray:
    """Per-pixel confidence of the projected label: ``c_min`` on a boundary, ``c_max`` far away."""
    edges = class_boundaries(labels, unknown)
    if not edges.any():
        return np.full(labels.shape, max_confidence, dtype=np.float32)
    # exact Euclidean distance to the nearest boundary pixel (Felzenszwalb-Huttenlocher, as
    # scipy.ndimage.distance_transform_edt; the same values, about 4x faster)
    d = cv2.distanceTransform((~edges).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return (min_confidence + (max_confidence - min_confidence) * (1.0 - np.exp(-d / width))).astype(
        np.float32
    )


def _known_ids(labels: np.ndarray) -> np.ndarray:
    """The sorted class ids present in uint8 ``labels``, 255 (unknown) left out."""
    counts = np.bincount(labels.ravel(), minlength=256)[:UNKNOWN]
    return np.flatnonzero(counts).astype(labels.dtype)


@dataclass
class CRFRefiner:
    """Dense CRF refinement of projected labels on the preprocessed thermal frame.

    The unary's settings (``min_confidence``, ``max_confidence``, ``boundary_width``) left at
    ``None`` come from the preset's ``refiner:`` block (a tuned preset carries them), else from
    :data:`UNARY_DEFAULTS`.

    Attributes:
        preset: preset name or path (used when ``params`` is None).
        params: CRF parameters with exactly one ``theta_beta`` (the thermal band).
        min_confidence: confidence of the projected class on a projected class boundary.
        max_confidence: confidence far from boundaries.
        boundary_width: e-folding distance (pixels) of the confidence's rise away from a boundary.
        downsample: run mean field on a grid this many times coarser (``None``: the preset's
            ``downsample``; 1 = full resolution, the behaviour before presets had the key).
        upsample: ``bilinear`` or ``unary`` (``None``: the preset's), see
            :mod:`autoseg.crf.dense.multiscale`.
        iterations: mean-field iterations (``None``: the preset's).
    """

    preset: str = "thermal-frame"
    params: CRFParams | None = None
    min_confidence: float | None = None
    max_confidence: float | None = None
    boundary_width: float | None = None
    downsample: int | None = None
    upsample: str | None = None
    iterations: int | None = None
    name: str = field(default="crf", init=False)

    def __post_init__(self) -> None:
        if self.params is None:
            self.params = load_preset(self.preset)
        if isinstance(self.params, dict):
            from autoseg.crf.dense import params_from_dict

            self.params = params_from_dict(self.params, origin="refiner options")
        self._override_resolution()
        block = self.params.extra.get("refiner") or {}
        unknown = set(block) - set(UNARY_DEFAULTS)
        if unknown:
            raise ValueError(
                f"preset {self.params.name!r}: unknown refiner keys "
                f"{sorted(unknown)}; known: {sorted(UNARY_DEFAULTS)}"
            )
        for key, default in UNARY_DEFAULTS.items():
            if getattr(self, key) is None:
                setattr(self, key, float(block.get(key, default)))
        if self.params.num_bands != 1:
            raise ValueError(
                f"the frame CRF conditions on one band (the thermal frame); preset "
                f"{self.params.name!r} has {self.params.num_bands} theta_beta values"
            )
        lo, hi, width = self._unary_settings()
        if not 0.0 < lo <= hi < 1.0:
            raise ValueError(f"need 0 < min_confidence <= max_confidence < 1; got {lo}, {hi}")
        if width <= 0:
            raise ValueError(f"boundary_width must be > 0 pixels; got {width}")

    def _override_resolution(self) -> None:
        """Apply the ``downsample`` / ``upsample`` / ``iterations`` options (validated there)."""
        assert isinstance(self.params, CRFParams)
        if self.downsample is not None:
            self.params = self.params.with_values(downsample=self.downsample)
        if self.upsample is not None:
            self.params = self.params.with_values(upsample=self.upsample)
        if self.iterations is not None:
            if isinstance(self.iterations, bool) or not isinstance(self.iterations, int):
                raise ValueError(f"CRF iterations must be a whole number; got {self.iterations!r}")
            self.params = self.params.with_values(iterations=self.iterations)

    def _unary_settings(self) -> tuple[float, float, float]:
        """``(min_confidence, max_confidence, boundary_width)``, all set by ``__post_init__``."""
        lo, hi, width = self.min_confidence, self.max_confidence, self.boundary_width
        assert lo is not None and hi is not None and width is not None  # set in __post_init__
        return lo, hi, width

    def probabilities(self, projected: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The unary's probabilities ``(K, H, W)`` and the ``K`` class ids they stand for."""
        known = projected != UNKNOWN
        ids = _known_ids(projected)
        k = ids.size
        lo, hi, width = self._unary_settings()
        conf = boundary_confidence(projected, min_confidence=lo, max_confidence=hi, width=width)
        conf = np.maximum(conf, np.float32(1.0 / k + 1e-3)) if k > 1 else conf
        rest = (1.0 - conf) / max(k - 1, 1)
        index = np.zeros(256, dtype=np.intp)
        index[ids] = np.arange(k)
        own = index[projected][None] == np.arange(k)[:, None, None]
        probs = np.where(own, conf, rest).astype(np.float32, copy=False)
        probs[:, ~known] = np.float32(1.0 / max(k, 1))
        return probs, ids

    def refine(self, image: np.ndarray, projected: np.ndarray) -> np.ndarray:
        """Refine ``projected`` (uint8 ``(H, W)``) on the preprocessed frame ``image``.

        Args:
            image: preprocessed uint8 ``(H, W)`` thermal frame (:func:`autoseg.thermal.preprocess`).
            projected: uint8 ``(H, W)`` projected labels, 255 = unknown.

        Returns:
            uint8 ``(H, W)`` refined labels (same ids; 255 where ``projected`` is 255).
        """
        image = np.asarray(image)
        projected = np.asarray(projected)
        if image.ndim == 3 and image.shape[-1] in (3, 4):
            image = image[..., 0]
        if image.shape != projected.shape or projected.ndim != 2:
            raise ValueError(
                f"thermal frame {image.shape} and projected labels "
                f"{projected.shape} must be the same (H, W)"
            )
        known = projected != UNKNOWN
        if _known_ids(projected).size < 2:
            return projected.astype(np.uint8, copy=True)
        probs, ids = self.probabilities(projected)
        assert self.params is not None
        q = dense_crf(probs, image[None].astype(np.float32), self.params)
        out = ids[np.argmax(q, axis=0)].astype(np.uint8)
        out[~known] = UNKNOWN
        return out


register("crf", CRFRefiner)
