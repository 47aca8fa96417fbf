"""Refinement that never crosses the horizon nor erases a class the projection saw.

The render knows where the sky is: a pixel whose ray leaves the terrain above the geometric
horizon is sky (render code 254, :mod:`autoseg.render`); every other pixel looks at the ground,
whether the rasters cover it or not (the unknown band under the horizon, 255, is ground too).
Superpixels know nothing of that: SLIC's ``enforce_connectivity`` merges small segments under the
horizon into a sky segment (or the reverse), and the majority vote then paints terrain as sky or
erases the sky. Two rules keep any refiner honest:

1. **Regions.** Segments are split by region before the vote (:func:`split_segments`): the sky
   part and the ground part of a segment vote separately, so a segment straddling the horizon can
   neither turn terrain into sky nor sky into terrain. After any refiner (vote, CRF, SAM, a
   third-party one), a pixel whose refined class the projection never gave in its region gets its
   projected label back (:func:`protect`): the sky region stays sky, and sky cannot appear on the
   ground. The projected horizon is itself only as good as the pose: within a **horizon band**
   (:func:`horizon_band`, a few attitude sigmas in pixels either side of it) :func:`protect`
   undoes nothing, so a refiner that follows thermal edges (the frame CRF) may still move the
   horizon onto the edge. The vote stays split there too: a segment's majority knows nothing
   of edges (letting whole segments vote in a 12 px band costs SLIC 0.03 CM-6 and 0.06 CM-3
   trajectory-averaged mIoU on the tuning campaign).
2. **Keep a class.** A class the projection gave to at least :attr:`Protection.min_class_fraction`
   of the frame, which the refiner left with less than :attr:`Protection.keep_fraction` of its
   projected pixels (no segment carried a majority of it), keeps its projected pixels.

Regions are small integers (:data:`GROUND`, :data:`SKY`), built from the render's raw codes by
:func:`frame_regions`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autoseg.refine.base import UNKNOWN, Segments

GROUND = 0
"""Region of pixels looking at the ground (terrain, or the unknown band under the horizon)."""
SKY = 1
"""Region of pixels above the geometric horizon (render code 254)."""
NUM_REGIONS = 2

RENDER_SKY = 254
"""The render's sky code (:data:`autoseg.render.SKY`)."""


def frame_regions(render_labels: np.ndarray) -> np.ndarray:
    """The region of every pixel from the render's raw labels (254 = sky).

    Args:
        render_labels: uint8 ``(H, W)`` land cover ids as rendered (254 sky, 255 unknown).

    Returns:
        uint8 ``(H, W)``: :data:`SKY` where the render says sky, :data:`GROUND` elsewhere.
    """
    return (np.asarray(render_labels) == RENDER_SKY).astype(np.uint8)


def _check_regions(regions: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    regions = np.asarray(regions)
    if regions.shape != tuple(shape):
        raise ValueError(f"regions {regions.shape} and labels {tuple(shape)} differ in shape")
    if regions.size and (regions.min() < 0 or regions.max() >= NUM_REGIONS):
        raise ValueError(
            f"regions must hold {GROUND} (ground) or {SKY} (sky); build them with frame_regions"
        )
    return regions


def horizon_band(regions: np.ndarray, width_px: float) -> np.ndarray:
    """Pixels within ``width_px`` of the sky / ground border (both sides); bool ``(H, W)``."""
    regions = np.asarray(regions)
    border = np.zeros(regions.shape, dtype=bool)
    dv = regions[1:] != regions[:-1]
    border[1:] |= dv
    border[:-1] |= dv
    dh = regions[:, 1:] != regions[:, :-1]
    border[:, 1:] |= dh
    border[:, :-1] |= dh
    if width_px <= 0 or not border.any():
        return np.zeros(regions.shape, dtype=bool)
    from scipy.ndimage import distance_transform_edt

    return distance_transform_edt(~border) <= width_px


def split_segments(segments: Segments, regions: np.ndarray) -> Segments:
    """Split every segment along region borders (a segment's sky and ground parts part ways).

    A partition's segment ``s`` becomes ``s * NUM_REGIONS + region``; a mask becomes one mask per
    region it touches, adjacent in the stack (they are disjoint, so the painting order of the
    stack is kept).
    """
    regions = _check_regions(regions, segments.shape)
    if segments.label_map is not None:
        seg = segments.label_map.astype(np.int64, copy=False)
        split = np.where(seg >= 0, seg * NUM_REGIONS + regions, -1)
        return Segments(label_map=split)
    assert segments.masks is not None
    masks = segments.masks
    if masks.shape[0] == 0:
        return segments
    parts = np.stack([masks & (regions == r)[None] for r in range(NUM_REGIONS)], axis=1)
    parts = parts.reshape(-1, *masks.shape[1:])  # mask 0 ground, mask 0 sky, mask 1 ground, ...
    keep = parts.reshape(parts.shape[0], -1).any(axis=1)
    return Segments(masks=parts[keep])


@dataclass(frozen=True)
class Protection:
    """The keep-a-class rule's thresholds (see the module docstring).

    Attributes:
        min_class_fraction: a class the projection gave to at least this share of the frame's
            pixels is protected (0.005: about 1,600 pixels of a 640 x 512 frame).
        keep_fraction: a protected class left with less than this share of its projected pixels
            gets its projected pixels back.
        horizon_band_sigmas: half-width of the horizon band, in attitude sigmas (converted to
            pixels by the caller: ``f * sigma_attitude``).
    """

    min_class_fraction: float = 0.005
    keep_fraction: float = 0.25
    horizon_band_sigmas: float = 3.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_class_fraction <= 1.0:
            raise ValueError(
                f"min_class_fraction must lie in [0, 1], got {self.min_class_fraction}"
            )
        if not 0.0 <= self.keep_fraction <= 1.0:
            raise ValueError(f"keep_fraction must lie in [0, 1], got {self.keep_fraction}")


@dataclass(frozen=True)
class Protected:
    """What :func:`protect` did to a frame.

    Attributes:
        labels: uint8 ``(H, W)`` protected labels.
        crossed: pixels given back their projected label by the region rule.
        restored: class ids given back their projected pixels by the keep-a-class rule.
    """

    labels: np.ndarray
    crossed: int
    restored: tuple[int, ...]


def protect(
    projected: np.ndarray,
    refined: np.ndarray,
    regions: np.ndarray,
    rule: Protection | None = None,
    *,
    band: np.ndarray | None = None,
    unknown: int = UNKNOWN,
) -> Protected:
    """Undo what a refiner may not do: cross the horizon, or erase a large projected class.

    Args:
        projected: uint8 ``(H, W)`` projected labels (class-set ids, 255 unknown).
        refined: uint8 ``(H, W)`` the refiner's labels.
        regions: ``(H, W)`` :data:`GROUND` / :data:`SKY` (:func:`frame_regions`).
        rule: thresholds of the keep-a-class rule (default :class:`Protection`).
        band: bool ``(H, W)`` horizon band (:func:`horizon_band`) where the region rule is not
            applied; None: none.
        unknown: the unknown id (never protected).

    Returns:
        The protected labels and what was undone.
    """
    rule = rule or Protection()
    projected = np.asarray(projected)
    refined = np.asarray(refined)
    if projected.shape != refined.shape:
        raise ValueError(f"projected {projected.shape} and refined {refined.shape} differ in shape")
    regions = _check_regions(regions, projected.shape)
    out = refined.astype(np.uint8, copy=True)
    crossed = 0
    for r in range(NUM_REGIONS):
        inside = regions == r
        allowed = np.bincount(projected[inside].ravel(), minlength=256) > 0
        if band is not None:
            inside &= ~band
        bad = inside & ~allowed[out]
        n = int(bad.sum())
        if n:
            out[bad] = projected[bad]
            crossed += n
    size = projected.size
    before = np.bincount(projected.ravel(), minlength=256)
    after = np.bincount(out.ravel(), minlength=256)
    large = before >= max(rule.min_class_fraction * size, 1)
    large[unknown] = False
    erased = large & (after < rule.keep_fraction * before)
    if erased.any():
        back = erased[projected] & (out != projected)
        out[back] = projected[back]
    return Protected(out, crossed, tuple(int(c) for c in np.flatnonzero(erased)))
