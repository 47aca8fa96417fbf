"""A batch of frames of one trajectory: label each, write its outputs (see :mod:`autoseg.layout`).

:func:`label_frames` never lets one bad frame stop the batch.
"""

from __future__ import annotations

import json
import traceback
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from autoseg import classes, thermal
from autoseg.campaign import Frame, FramePose
from autoseg.confidence import ignore_below
from autoseg.layout import OutputLayout
from autoseg.metrics import IGNORE, confidence_histogram, confusion_matrix
from autoseg.outputs import (
    OutputFullError,
    files_bytes,
    is_out_of_space,
    overlay,
    read_label_png,
    write_json,
    write_label_png,
    write_png_gray,
    write_png_rgb,
)
from autoseg.pipeline.labeler import FrameLabeler
from autoseg.refine.regions import SKY
from autoseg.results import FrameOutcome


def _read_truth(frame: Frame, lut: np.ndarray, shape: tuple[int, int]) -> np.ndarray | None:
    source = frame.label_source
    if source is None:
        return None
    truth = read_label_png(source)
    if truth.shape != shape:
        raise ValueError(
            f"ground truth {source} is {truth.shape[1]}x{truth.shape[0]}, the frame "
            f"{shape[1]}x{shape[0]}; labels must be in the raw frame geometry"
        )
    return lut[truth]


def unknown_fraction(projected: np.ndarray, regions: np.ndarray | None) -> float:
    """Share of the non-sky pixels of ``projected`` that are unknown (255); 0 if all is sky."""
    ground = np.ones(projected.shape, bool) if regions is None else regions != SKY
    n = int(np.count_nonzero(ground))
    if n == 0:
        return 0.0
    return float(np.count_nonzero((projected == classes.UNKNOWN) & ground) / n)


def frame_files(layout: OutputLayout, trajectory: str, stem: str) -> list[Path]:
    """The files one finished frame leaves under ``layout`` (its record last)."""
    return [
        layout.projected(trajectory, stem),
        layout.labels(trajectory, stem),
        layout.confidence(trajectory, stem),
        layout.overlay(trajectory, stem),
        layout.record(trajectory, stem),
    ]


def pose_record(frame: Frame, pose: FramePose) -> dict[str, Any]:
    """The pose a frame is labelled with, for its record (JSON-friendly).

    ``time`` is the frame's frames.csv timestamp in seconds (the pose log is read at it plus
    the trajectory's ``time_offset_s``), ``lat``/``lon`` in degrees (WGS84), ``alt`` the
    orthometric height in metres (the altitude datum resolved), the quaternions ``[w, x, y,
    z]``: ``q_ned_body`` interpolated from poses.csv, ``q_body_cam`` from gimbal.csv (None:
    the fixed mount rotation).
    """
    q_cam = getattr(pose, "q_body_cam", None)
    return {
        "time": float(frame.timestamp),
        "lat": float(pose.lat),
        "lon": float(pose.lon),
        "alt": float(pose.height),
        "q_ned_body": [float(v) for v in pose.q_ned_body],
        "q_body_cam": None if q_cam is None else [float(v) for v in q_cam],
    }


def label_frames(  # noqa: C901 (the per-frame loop: reuse, label, score, record, isolate errors)
    labeler: FrameLabeler,
    trajectory: str,
    frames: list[Frame],
    poses: list[FramePose],
    layout: OutputLayout,
    *,
    truth_lut: np.ndarray | None,
    fingerprint: str,
    on_frame: Callable[[FrameOutcome], None] | None = None,
) -> list[FrameOutcome]:
    """Label a batch of frames and write their outputs; finished frames are reused.

    A frame is finished when its record (``records/<stem>.json``, written last and atomically)
    carries the same settings ``fingerprint``; a record an older version left under
    ``frames/`` is moved to ``records/`` first (:meth:`OutputLayout.adopt_legacy_record`). Errors in one frame are recorded in its outcome
    (``status="failed"``) and the batch goes on, except a full output folder: the frame's partial
    outputs are removed and :class:`autoseg.outputs.OutputFullError` stops the batch (the
    frames finished keep their records).

    Raises:
        OutputFullError: a write failed with ENOSPC / EDQUOT; it names ``layout.root`` and the
            space the frames left need (from the bytes of the frames written so far).
    """
    scheme = labeler.scheme
    n = scheme.num_classes
    outcomes: list[FrameOutcome] = []
    written_bytes = written_frames = 0
    for i, (frame, pose) in enumerate(zip(frames, poses, strict=True)):
        layout.adopt_legacy_record(trajectory, frame.stem)
        record = layout.record(trajectory, frame.stem)
        outcome: FrameOutcome | None = None
        if record.exists():
            try:
                data = json.loads(record.read_text())
                if data.get("fingerprint") == fingerprint and layout.frame_complete(
                    trajectory, frame.stem
                ):
                    data.pop("fingerprint")
                    outcome = FrameOutcome(**{**data, "status": "reused"})
            except (ValueError, TypeError):  # JSON or model (pydantic) errors
                outcome = None  # a damaged record: redo the frame
        if outcome is None:
            try:
                raw = thermal.read_frame(frame.source)  # a store's object: read now
                result = labeler.label(raw, pose)
                assert result.confidence is not None
                written = result.refined
                threshold = labeler.settings.ignore_below
                if threshold is not None:
                    written = ignore_below(result.refined, result.confidence, threshold)
                write_label_png(layout.projected(trajectory, frame.stem), result.projected, scheme)
                write_label_png(layout.labels(trajectory, frame.stem), written, scheme)
                write_png_gray(layout.confidence(trajectory, frame.stem), result.confidence)
                write_png_rgb(
                    layout.overlay(trajectory, frame.stem),
                    overlay(result.thermal8, written, scheme),
                )
                cp = cr = hist = None
                if truth_lut is not None:
                    truth = _read_truth(frame, truth_lut, result.refined.shape)
                    if truth is not None:
                        cp = confusion_matrix(result.projected, truth, n).tolist()
                        cr = confusion_matrix(result.refined, truth, n).tolist()
                        hist = confidence_histogram(
                            result.confidence, result.refined == truth, truth != IGNORE
                        ).tolist()
                outcome = FrameOutcome(
                    trajectory,
                    frame.stem,
                    "done",
                    None,
                    cp,
                    cr,
                    dict(result.timings),  # a copy: the record's timings also take strings
                    hist,
                    list(result.restored),
                    unknown_fraction(result.projected, result.regions),
                    pose=pose_record(frame, pose),
                )
                write_json(record, {**asdict(outcome), "fingerprint": fingerprint})
                written_bytes += files_bytes(frame_files(layout, trajectory, frame.stem))
                written_frames += 1
            except Exception as exc:  # one bad frame never stops the batch
                if is_out_of_space(exc):  # not the frame's fault: stop, keep what finished
                    for path in frame_files(layout, trajectory, frame.stem):
                        path.unlink(missing_ok=True)  # a partial frame, and room for records
                    raise OutputFullError(
                        layout.root,
                        written_bytes / written_frames if written_frames else 0.0,
                        len(frames) - i,
                        sum(o.status != "failed" for o in outcomes),
                    ) from exc
                reason = f"{frame.path}: {type(exc).__name__}: {exc}"
                outcome = FrameOutcome(trajectory, frame.stem, "failed", reason)
                outcome.timings["traceback"] = traceback.format_exc(limit=3)
        outcomes.append(outcome)
        if on_frame is not None:
            on_frame(outcome)
    return outcomes
