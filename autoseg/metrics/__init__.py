"""Confusion matrices, per-class IoU and the two mIoUs of the paper (one definition each).

Definitions (the paper's Tab. II reports both mIoUs):

* **Confusion matrix** of a class set with ``C`` classes (ids ``0..C-1``): an int64 array of
  shape ``(C, C + 1)``; row ``i`` = ground-truth class ``i``, column ``j < C`` = predicted class
  ``j``; the extra last column :data:`MISSED` counts valid ground-truth pixels whose prediction is
  ``ignore`` (255, unknown: ground the rasters do not cover). Ground-truth pixels equal to
  ``ignore`` are left out entirely.
* **IoU of class c** = ``TP / (TP + FP + FN)`` with ``TP = cm[c, c]``, ``FN = cm[c, :].sum() - TP``
  (row sum *including* the ``MISSED`` column: an unknown prediction is a miss of the true class)
  and ``FP = cm[:C, c].sum() - TP`` (the ``MISSED`` column is nobody's false positive). A class
  absent from both prediction and ground truth (``TP + FP + FN = 0``) has IoU NaN.
* **mIoU** = mean of the per-class IoUs over the classes whose IoU is not NaN (absent classes are
  left out of the mean, not counted as 0 or 1). NaN if every class is absent.
* **Dataset mIoU** = the mIoU of the confusion matrix summed over every frame of every trajectory.
* **Trajectory-averaged mIoU** = the arithmetic mean, over trajectories, of each trajectory's mIoU
  (each computed from that trajectory's summed matrix); trajectories with no valid ground-truth
  pixel (mIoU NaN) are left out.
* **Frame mIoU** (plots only) = the mIoU of one frame's matrix.

Confidence maps (uint8, probability x 255, see :mod:`autoseg.confidence`) are scored from a
**confidence histogram**: int64 ``(256, 2)``, row = confidence value, column 0 = wrong labels,
column 1 = right labels, over the pixels whose ground truth is valid (an unknown prediction is
wrong). From it:

* **coverage curve**: keep the most confident pixels first; at each confidence threshold,
  *coverage* = kept pixels / valid pixels and *kept accuracy* = right kept pixels / kept pixels;
* **kept accuracy at coverage c** (:func:`accuracy_at_coverage`): the curve read at ``c``, the
  last confidence value's pixels taken in proportion;
* **reliability**: in bins of predicted confidence, the mean prediction against the observed
  accuracy; **ECE** = their absolute difference averaged with pixel-count weights.

One module per idea, every name re-exported here (``from autoseg.metrics import mean_iou``):
:mod:`~autoseg.metrics.confusion` (confusion matrices, IoU, the summary) and
:mod:`~autoseg.metrics.confidence` (the confidence histogram and what is read from it).
"""

from autoseg.metrics.confidence import (
    CONFIDENCE_LEVELS,
    accuracy_at_coverage,
    confidence_histogram,
    confidence_summary,
    coverage_curve,
    reliability,
)
from autoseg.metrics.confusion import (
    IGNORE,
    MISSED,
    ConfusionAccumulator,
    confusion_matrix,
    iou_per_class,
    mean_iou,
    summarize,
)

__all__ = [
    "CONFIDENCE_LEVELS",
    "ConfusionAccumulator",
    "IGNORE",
    "MISSED",
    "accuracy_at_coverage",
    "confidence_histogram",
    "confidence_summary",
    "confusion_matrix",
    "coverage_curve",
    "iou_per_class",
    "mean_iou",
    "reliability",
    "summarize",
]
