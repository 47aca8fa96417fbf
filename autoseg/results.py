"""Typed results of a run: a frame's outcome, a trajectory's summary, the campaign's metrics.

These models are the one definition of what the pipeline hands from step to step and of the two
files a run's figures live in (see ``docs/metrics.md``):

- :class:`FrameOutcome`: what happened to one frame (the per-frame record
  ``OUT/<trajectory>/records/<stem>.json`` holds it plus the settings fingerprint);
- :class:`TrajectorySummary`: ``OUT/<trajectory>/metrics.json``;
- :class:`CampaignMetrics`: ``OUT/metrics.json`` (also what the campaign flow returns);
- :class:`RunRecord`: ``OUT/run.json``, how the run was made (campaign, settings, terrain,
  configuration, MLflow run).

Both ``metrics.json`` files carry ``schema_version`` (:data:`SCHEMA_VERSION`), ``run.json``
carries its own (:data:`RUN_SCHEMA_VERSION`); their JSON schemas are generated from these models
(:func:`autoseg.result_files.json_schemas`) and shipped as ``autoseg/data/metrics.schema.json``,
``autoseg/data/trajectory-metrics.schema.json`` and ``autoseg/data/run.schema.json``
(``python -m autoseg.result_files`` rewrites them; a test fails when they are stale). Files
written before the version existed read as version 0 (:mod:`autoseg.result_files` reads them).
"""

from __future__ import annotations

from dataclasses import field
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic.dataclasses import dataclass

from autoseg.refine.registry import RefinerChoice

SCHEMA_VERSION = 1
"""Version of both ``metrics.json`` schemas; raise it when a field changes meaning or goes."""

RUN_SCHEMA_VERSION = 1
"""Version of the ``run.json`` schema; raise it when a field changes meaning or goes."""

SCHEMA_FILES = {
    "campaign": "metrics.schema.json",
    "trajectory": "trajectory-metrics.schema.json",
    "run": "run.schema.json",
}
"""The shipped schema of each file, in ``autoseg/data/``."""

KINDS = ("projected", "refined")
"""The two label kinds evaluated: the raw projection and the refined labels."""


def _none(value: Any) -> bool:
    return value is None


def _optional(description: str) -> Any:
    """An optional field left out of the JSON when it is None (absent means: not measured)."""
    return Field(default=None, exclude_if=_none, description=description)


@dataclass
class FrameOutcome:
    """What happened to one frame (JSON-friendly; the per-frame record holds it)."""

    trajectory: str
    stem: str
    status: Literal["done", "reused", "failed"]
    reason: str | None = None
    confusion_projected: list[list[int]] | None = None
    confusion_refined: list[list[int]] | None = None
    #: seconds per stage; a failed frame's ``traceback`` (text) is kept here too
    timings: dict[str, float | str] = field(default_factory=dict)
    confidence_histogram: list[list[int]] | None = None
    restored: list[int] = field(default_factory=list)
    #: share of the ground (non-sky) pixels whose projected label is unknown (255): land cover
    #: or elevation missing under the view; None for records of older runs
    unknown_fraction: float | None = None
    #: the pose the frame was labelled with (:func:`autoseg.pipeline.pose_record`); None for
    #: older records
    pose: dict[str, Any] | None = None

    def matrices(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The confusion matrices as arrays (None without ground truth)."""
        cp = self.confusion_projected
        cr = self.confusion_refined
        return (
            None if cp is None else np.asarray(cp, np.int64),
            None if cr is None else np.asarray(cr, np.int64),
        )


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class FrameNote(_Model):
    """A frame that failed or was skipped, and why."""

    frame: str
    reason: str | None


class DegradedFrame(_Model):
    """A frame labelled with more unknown ground than ``quality.max_unknown_fraction``."""

    frame: str
    unknown_fraction: float


class FrameCounts(_Model):
    """How many frames ended how (``done`` counts ``reused`` too)."""

    done: int = 0
    reused: int = 0
    failed: int = 0
    skipped: int = 0
    with_ground_truth: int = 0
    degraded: int = 0


class TrajectoryScore(_Model):
    """One trajectory's mIoU and per-class IoU (:func:`autoseg.metrics.summarize`'s entries)."""

    miou: float | None
    iou: dict[str, float | None]
    pixels: int
    frames: int | None = _optional("frames with ground truth")


class DatasetScore(_Model):
    """Campaign-level figures of one label kind (:func:`autoseg.metrics.summarize`)."""

    classes: list[str]
    dataset_miou: float | None
    trajectory_averaged_miou: float | None
    iou: dict[str, float | None]
    pixels: int
    trajectories: dict[str, TrajectoryScore]
    confusion_matrix: list[list[int]]


class CoverageCurve(_Model):
    """Kept-pixel accuracy at coverages 0.05, 0.10, ... 1.00."""

    coverage: list[float]
    accuracy: list[float | None]


class ReliabilityBin(_Model):
    """One bin of the reliability diagram."""

    lo: float
    hi: float
    predicted: float
    observed: float
    pixels: int


class Reliability(_Model):
    """Reliability diagram and expected calibration error (None without pixels)."""

    bins: list[ReliabilityBin]
    ece: float | None


class ConfidenceSummary(_Model):
    """:func:`autoseg.metrics.confidence_summary` of the confidence maps against the truth."""

    pixels: int
    accuracy: float | None
    accuracy_at_coverage: dict[str, float | None]
    coverage_curve: CoverageCurve
    reliability: Reliability
    histogram: list[list[int]]


class PerFrameMiou(_Model):
    """mIoU of each frame with ground truth, in frames.csv order."""

    frame: list[str]
    projected: list[float | None]
    refined: list[float | None]


class KindMatrices(_Model):
    """A trajectory's summed confusion matrices, ``(C, C + 1)`` each."""

    projected: list[list[int]]
    refined: list[list[int]]


class _Versioned(BaseModel):
    model_config = ConfigDict(extra="forbid")

    schema_version: int = Field(
        default=SCHEMA_VERSION,
        ge=0,
        description="version of this file's schema (0: written before versions existed)",
    )

    def to_json(self) -> dict[str, Any]:
        """The JSON document (optional sections that were not measured are left out)."""
        return self.model_dump(mode="json")


class TrajectorySummary(_Versioned):
    """``OUT/<trajectory>/metrics.json``: one trajectory's frames and figures."""

    trajectory: str
    class_set: str
    frames: FrameCounts
    failures: list[FrameNote] = Field(default_factory=list)
    degraded: list[DegradedFrame] = Field(default_factory=list)
    max_unknown_fraction: float | None = None
    projected: TrajectoryScore | None = _optional("projected labels (frames with truth)")
    refined: TrajectoryScore | None = _optional("refined labels (frames with truth)")
    per_frame_miou: PerFrameMiou | None = _optional("mIoU per frame with ground truth")
    confusion: KindMatrices | None = _optional("summed confusion matrices")
    confidence: ConfidenceSummary | None = _optional("confidence maps against the truth")
    restored_classes: list[str] | None = _optional("classes the refiner put back")
    mlflow_run_id: str | None = _optional("the trajectory's nested MLflow run")

    def score(self, kind: str) -> TrajectoryScore | None:
        """The ``projected`` or ``refined`` score (None without ground truth)."""
        return self.projected if kind == "projected" else self.refined


class TrajectoryEntry(_Model):
    """A trajectory as ``OUT/metrics.json`` lists it (its own file has the rest)."""

    frames: FrameCounts
    projected: TrajectoryScore | None = _optional("projected labels")
    refined: TrajectoryScore | None = _optional("refined labels")
    mlflow_run_id: str | None = _optional("the trajectory's nested MLflow run")


class CampaignMetrics(_Versioned):
    """``OUT/metrics.json``: the campaign's frames and figures (and what the flow returns).

    A run stopped by a full output folder writes only ``stopped``, ``frames.done`` and
    ``finished``; every other run has ``class_set`` and ``refiner``.
    """

    class_set: str | None = None
    refiner: str | None = None
    frames: FrameCounts = Field(default_factory=FrameCounts)
    failures: dict[str, list[FrameNote]] = Field(default_factory=dict)
    degraded: dict[str, list[DegradedFrame]] = Field(default_factory=dict)
    projected: DatasetScore | None = _optional("projected labels, dataset level")
    refined: DatasetScore | None = _optional("refined labels, dataset level")
    confidence: ConfidenceSummary | None = _optional("confidence maps, all trajectories")
    refiner_choice: RefinerChoice | None = _optional("the refiner used and why")
    trajectories: dict[str, TrajectoryEntry] = Field(default_factory=dict)
    mlflow_run_id: str | None = _optional("the campaign's MLflow run")
    mlflow: str | None = _optional("a link to the campaign's MLflow run")
    stopped: str | None = _optional("why the run stopped early (output folder full)")
    finished: dict[str, list[str]] | None = _optional("frames finished before the stop")
    report: str | None = _optional("report.html's path (in the flow's return value only)")

    @model_validator(mode="after")
    def _complete(self) -> CampaignMetrics:
        if self.stopped is None and (self.class_set is None or self.refiner is None):
            raise ValueError("a campaign's metrics need class_set and refiner (or stopped)")
        return self

    def score(self, kind: str) -> DatasetScore | None:
        """The ``projected`` or ``refined`` figures (None without ground truth)."""
        return self.projected if kind == "projected" else self.refined


class RunSettings(_Model):
    """The labelling settings of a run (``run.json``'s ``settings``); None: not recorded."""

    refiner: str | None = None
    class_set: str | None = None
    refiner_options: dict[str, Any] = Field(default_factory=dict)
    ignore_below: float | None = None


class RunRecord(BaseModel):
    """``OUT/run.json``: how a campaign run was made (written once, after its metrics).

    Every field is optional on reading (a record written before versions, or by hand in a test,
    may hold only some); the campaign flow writes all of them, ``null`` where nothing applies
    (no MLflow run: ``mlflow_run_id`` and ``mlflow_tracking_uri`` are ``null``).
    """

    model_config = ConfigDict(extra="forbid")

    schema_version: int = Field(
        default=RUN_SCHEMA_VERSION,
        ge=0,
        description="version of run.json's schema (0: written before versions existed)",
    )
    campaign: str | None = Field(default=None, description="the campaign folder labelled")
    out: str | None = Field(default=None, description="the output folder (--out)")
    settings: RunSettings = Field(default_factory=RunSettings)
    refiner_choice: RefinerChoice | None = Field(default=None, description="refiner and why")
    terrain: str | None = Field(default=None, description="the terrain folder used")
    fingerprint: str | None = Field(default=None, description="settings + inputs fingerprint")
    mlflow_run_id: str | None = Field(default=None, description="the campaign's MLflow run")
    mlflow_tracking_uri: str | None = None
    config: dict[str, Any] | None = Field(
        default=None, description="the campaign configuration (campaign.yaml, resolved)"
    )
    vertical_datum: dict[str, Any] | None = Field(
        default=None, description="how pose heights became orthometric (the geoid used)"
    )
    terrain_info: dict[str, Any] | None = Field(
        default=None, description="the terrain's terrain.json"
    )
    coverage_warnings: list[str] = Field(
        default_factory=list, description="coverage shortfalls let through by a flag"
    )

    def to_json(self) -> dict[str, Any]:
        """The JSON document (every field, ``null`` where unset)."""
        return self.model_dump(mode="json")
