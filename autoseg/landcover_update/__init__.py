"""A land cover map corrected by the whole flight (issue 16, part 1).

Every labelled frame is evidence about the ground. :func:`ground_points` back-projects each pixel
through its depth buffer (metres along the optical axis, as :class:`autoseg.render.LabelRenderer`
returns it) onto the map frame with exactly the renderer's geometry (see docs/conventions.md,
"Projection"): the undistorted ray ``(x, y, 1)`` of the raw pixel centre, rotated by
``R_render_cam``, scaled by the depth, horizontal offsets multiplied by the UTM scale factor ``k``:
``E = E0 + k depth (R (x, y, 1))_x``, same for ``N``. The ground point falls into one cell of the
campaign's land cover grid (the grid of ``SemanticTerrain.landcover``).

:class:`LandcoverEvidence` accumulates one class histogram per cell (class-set ids) over all frames
(one ``np.bincount`` over flat ``cell * n_classes + class`` keys per frame). Evidence is a plain
sum, so accumulators built per batch or per worker merge by addition (:meth:`merge`, ``+``).

Weight of one pixel (:func:`pixel_weights`): ``confidence x coverage x resolution``, with ``a``
the pixel's ground footprint, ``a = depth^2 cos(theta) / (fx fy cos(i))`` (``theta`` the angle of
the ray from the optical axis, ``i`` its incidence on level ground, ``cos(i)`` clamped at 0.05),
and ``A`` the cell's area:

* ``a <= A``: ``a / A``, the fraction of the cell the pixel stands for, so a frame that sees a
  whole cell at fine resolution adds about one (times its confidence) to that cell;
* ``a > A``: ``A / a``: a pixel larger than the cell mixes several cells and its position is
  uncertain by about its size; its evidence falls with its footprint (the ``1 / area`` of the
  ground resolution).

The weight is thus in "frames' worth" of evidence; a cell's total is about the number of frames
that saw it well, times their confidence.

:func:`corrected_landcover` decides per cell: where the total weight reaches ``min_weight`` and
the winning class holds at least ``min_share`` of it, the flight's class; elsewhere the original
map. The flight's classes are class-set ids (e.g. CM-6), coarser than the land cover scheme
(Dynamic World's grass, crops and shrub are all CM-6 ``low_vegetation``); the corrected map stays
in the land cover scheme, so it can replace the original anywhere (rendering, other class sets):

* a cell whose original class maps to the winning class-set class keeps its original class
  (no information is lost where the flight agrees);
* a cell that changes class takes the **campaign's representative** land cover class of the
  winning class-set class: the most common original land cover class mapping to it over the cells
  the flight saw (over the whole map if the flight saw none; the lowest id mapping to it if the
  map has none).

Sky and unknown labels (255, the class set's ``sky`` id) are no evidence about the ground.

One module per step, every name re-exported here (``from autoseg.landcover_update import X``):
:mod:`~autoseg.landcover_update.backprojection` (ground points, footprints, pixel weights),
:mod:`~autoseg.landcover_update.evidence` (the accumulator, evidence from a run's outputs),
:mod:`~autoseg.landcover_update.corrected` (the corrected map, its IoU, record and COG).
"""

from autoseg.landcover_update.backprojection import (
    MIN_COS_INCIDENCE,
    RELIEF_M,
    GroundPoints,
    ground_points,
    pixel_footprint,
    pixel_weights,
    relief_factor,
)
from autoseg.landcover_update.corrected import (
    CORRECTED_JSON,
    CORRECTED_TIF,
    MIN_SHARE,
    MIN_WEIGHT,
    CorrectedMap,
    class_iou,
    corrected_landcover,
    corrected_record,
    write_corrected_landcover,
)
from autoseg.landcover_update.evidence import (
    SURFACE_HEIGHT_M,
    LandcoverEvidence,
    evidence_from_outputs,
)

__all__ = [
    "CORRECTED_JSON",
    "CORRECTED_TIF",
    "CorrectedMap",
    "GroundPoints",
    "LandcoverEvidence",
    "MIN_COS_INCIDENCE",
    "MIN_SHARE",
    "MIN_WEIGHT",
    "RELIEF_M",
    "SURFACE_HEIGHT_M",
    "class_iou",
    "corrected_landcover",
    "corrected_record",
    "evidence_from_outputs",
    "ground_points",
    "pixel_footprint",
    "pixel_weights",
    "relief_factor",
    "write_corrected_landcover",
]
