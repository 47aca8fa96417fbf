"""The corrected land cover decided from the evidence, its record and its COG.

:func:`corrected_landcover` (how class-set ids map back: :mod:`autoseg.landcover_update`),
:func:`class_iou` to score it, :func:`corrected_record` and :func:`write_corrected_landcover`
for a run's ``OUT/`` (:data:`CORRECTED_TIF`, :data:`CORRECTED_JSON`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from affine import Affine

from autoseg import classes
from autoseg.landcover_update.evidence import LandcoverEvidence

#: Defaults of :func:`corrected_landcover`: least total weight, least share of the winner.
MIN_WEIGHT = 0.2
MIN_SHARE = 0.7


@dataclass(frozen=True)
class CorrectedMap:
    """The corrected land cover and what decided it.

    Attributes:
        landcover: uint8 ``(rows, cols)`` in the land cover scheme (255 nodata as the original).
        winner: uint8 ``(rows, cols)`` the flight's class-set class per cell (255: no evidence).
        decided: bool ``(rows, cols)``, the flight's evidence decided the cell.
        changed: bool ``(rows, cols)``, the cell's class-set class changed.
        seen: bool ``(rows, cols)``, any evidence reached the cell.
        representative: land cover id given to each class-set id when a cell changes to it
            (255: none).
    """

    landcover: np.ndarray
    winner: np.ndarray
    decided: np.ndarray
    changed: np.ndarray
    seen: np.ndarray
    representative: dict[int, int]


def corrected_landcover(
    evidence: LandcoverEvidence,
    original: np.ndarray,
    landcover_scheme: str,
    *,
    min_weight: float = MIN_WEIGHT,
    min_share: float = MIN_SHARE,
) -> CorrectedMap:
    """The corrected land cover: the flight's class where its evidence is enough, else the original.

    Args:
        evidence: the accumulated evidence (class-set ids).
        original: uint8 ``(rows, cols)`` the campaign's land cover (``landcover_scheme`` ids, 255
            nodata) on the evidence's grid.
        landcover_scheme: the original's class scheme (e.g. ``"dynamic-world"``).
        min_weight: least total weight (frames' worth of evidence) for the flight to decide.
        min_share: least share of that weight the winning class must hold.

    Returns:
        the corrected map (see :mod:`autoseg.landcover_update` for how class-set ids map back).
    """
    original = np.asarray(original)
    if original.shape != evidence.shape or original.dtype != np.uint8:
        raise ValueError(
            f"original land cover must be uint8 {evidence.shape}, got {original.dtype} "
            f"{original.shape}"
        )
    lut = classes.lookup_table(landcover_scheme, evidence.class_set)
    counts = evidence.counts
    total = counts.sum(axis=1)
    best = counts.argmax(axis=1)
    share = np.divide(
        counts[np.arange(len(best)), best], total, out=np.zeros_like(total), where=total > 0
    )
    seen = total > 0
    decided = seen & (total >= min_weight) & (share >= min_share)
    orig = original.ravel()
    orig_cs = lut[orig]
    winner = np.where(seen, best, 255).astype(np.uint8)
    lc_ids = np.asarray(classes.scheme(landcover_scheme).ids)
    lc_ids = lc_ids[lc_ids < 254]
    representative: dict[int, int] = {}
    hist_seen = np.bincount(orig[seen], minlength=256)
    hist_all = np.bincount(orig, minlength=256)
    for c in np.unique(best[decided]):
        members = lc_ids[lut[lc_ids] == c]
        if members.size == 0:
            representative[int(c)] = 255
            continue
        for hist in (hist_seen, hist_all):
            if hist[members].max() > 0:
                representative[int(c)] = int(members[np.argmax(hist[members])])
                break
        else:
            representative[int(c)] = int(members.min())
    rep_lut = np.full(256, 255, dtype=np.uint8)
    for c, lc in representative.items():
        rep_lut[c] = lc
    changed = decided & (orig_cs != best) & (rep_lut[best] != 255)
    out = orig.copy()
    out[changed] = rep_lut[best[changed]]
    shape = evidence.shape
    return CorrectedMap(
        out.reshape(shape),
        winner.reshape(shape),
        decided.reshape(shape),
        changed.reshape(shape),
        seen.reshape(shape),
        representative,
    )


def class_iou(
    predicted: np.ndarray, truth: np.ndarray, n_classes: int, mask: np.ndarray | None = None
) -> np.ndarray:
    """Per-class IoU of two label arrays (255 ignored, NaN for classes in neither), ``(n,)``."""
    p = np.asarray(predicted).ravel()
    t = np.asarray(truth).ravel()
    use = (p < n_classes) & (t < n_classes)
    if mask is not None:
        use &= np.asarray(mask).ravel()
    cm = np.bincount(
        t[use].astype(np.int64) * n_classes + p[use], minlength=n_classes * n_classes
    ).reshape(n_classes, n_classes)
    inter = np.diag(cm).astype(np.float64)
    union = cm.sum(0) + cm.sum(1) - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(union > 0, inter / union, np.nan)


#: The corrected land cover of a run, ``OUT/<name>`` (COG, the grid of the campaign's land cover).
CORRECTED_TIF = "landcover_corrected.tif"
#: Its record (cells seen, decided, changed; the settings; the first pass's figures with two).
CORRECTED_JSON = "landcover_corrected.json"


def corrected_record(
    fixed: CorrectedMap, evidence: LandcoverEvidence, **settings: Any
) -> dict[str, Any]:
    """What :data:`CORRECTED_JSON` records of a corrected map."""
    return {
        "frames": evidence.frames,
        "pixels": evidence.pixels,
        "class_set": evidence.class_set,
        "cells_seen": int(fixed.seen.sum()),
        "cells_decided": int(fixed.decided.sum()),
        "cells_changed": int(fixed.changed.sum()),
        "representative": {str(k): v for k, v in fixed.representative.items()},
        **settings,
    }


def write_corrected_landcover(
    path: str | Path,
    fixed: CorrectedMap,
    transform: Affine,
    crs: str,
    landcover_scheme: str,
    tags: Mapping[str, Any] | None = None,
) -> Path:
    """Write the corrected land cover as a COG (atomic: it appears complete or not at all).

    Same grid and scheme as the campaign's land cover; 255 nodata; the scheme's palette; the
    overviews by mode (classes stay classes).
    """
    from autoseg.outputs.geotiff import write_geotiff

    scheme = classes.scheme(landcover_scheme)
    colormap = dict(zip(scheme.ids, scheme.colors, strict=True))
    return write_geotiff(
        path,
        fixed.landcover,
        crs=crs,
        transform=transform,
        nodata=255,
        colormap=colormap,
        cog=True,
        overview_resampling="mode",
        band_names=(f"land cover ({landcover_scheme}) corrected by the flight",),
        tags={"landcover_scheme": landcover_scheme, **(tags or {})},
    )
