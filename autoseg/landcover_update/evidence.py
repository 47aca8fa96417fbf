"""Per-cell class histograms accumulated over a flight's frames, merged by addition.

:class:`LandcoverEvidence` (one ``np.bincount`` per frame, see :mod:`autoseg.landcover_update`);
:func:`evidence_from_outputs` reads a run's written labels and confidence back into it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from affine import Affine

from autoseg import classes
from autoseg.geo.camera import CameraModel
from autoseg.geo.pose import CameraPose
from autoseg.landcover_update.backprojection import (
    RELIEF_M,
    _render_rays,
    ground_points,
    pixel_weights,
)

if TYPE_CHECKING:
    from autoseg.campaign import Frame, FramePose
    from autoseg.layout import OutputLayout
    from autoseg.pipeline.labeler import FrameLabeler

#: Height above the terrain of the surface a class's pixels show, by class name (metres), for
#: :class:`LandcoverEvidence`'s ``surface_height_m``: off by default (on the demo campaign
#: back-projecting ``trees`` 12 m above the DEM did not help, docs/results.md).
SURFACE_HEIGHT_M: dict[str, float] = {}


class LandcoverEvidence:
    """Per-cell class histograms (class-set ids) accumulated over frames; merge by addition.

    Args:
        shape: ``(rows, cols)`` of the land cover grid.
        transform: the grid's affine transform (north-up, pixel corners).
        class_set: the class set of the labels added (e.g. ``"cm6"``).
        counts: an existing ``(rows * cols, n)`` float64 histogram (n = the class set's largest
            id + 1), e.g. from :meth:`from_arrays`; None: zeros.
        relief_m: the height spread of what stands on the ground, for :func:`relief_factor`.
        surface_height_m: height above the terrain of each class's visible surface, by class
            name (default :data:`SURFACE_HEIGHT_M`); labels are back-projected to that height.
    """

    def __init__(
        self,
        shape: tuple[int, int],
        transform: Affine,
        class_set: str,
        counts: np.ndarray | None = None,
        relief_m: float = RELIEF_M,
        surface_height_m: Mapping[str, float] | None = None,
        resolution_power: float = 0.0,
    ) -> None:
        self.relief_m = float(relief_m)
        self.resolution_power = float(resolution_power)
        if transform.b != 0 or transform.d != 0 or transform.a <= 0 or transform.e >= 0:
            raise ValueError(f"the land cover grid {tuple(transform)[:6]} is not north-up")
        self.shape = (int(shape[0]), int(shape[1]))
        self.transform = transform
        self.class_set = class_set
        scheme = classes.scheme(class_set)
        self.n_classes = max(scheme.ids) + 1
        self._ignored = np.ones(256, dtype=bool)  # labels that are no ground evidence
        self._ignored[list(scheme.ids)] = False
        if scheme.has_sky:
            self._ignored[scheme.id_of("sky")] = True
        heights = SURFACE_HEIGHT_M if surface_height_m is None else surface_height_m
        self.class_height = np.zeros(256, dtype=np.float64)
        for name, h in heights.items():
            if name in scheme.names:
                self.class_height[scheme.id_of(name)] = float(h)
        cells = self.shape[0] * self.shape[1]
        if counts is None:
            counts = np.zeros((cells, self.n_classes), dtype=np.float64)
        elif counts.shape != (cells, self.n_classes):
            raise ValueError(f"counts {counts.shape} do not fit {cells} cells x {self.n_classes}")
        self.counts = counts
        self.frames = 0
        self.pixels = 0

    @property
    def cell_area_m2(self) -> float:
        """Area of one cell (grid units squared)."""
        return float(abs(self.transform.a * self.transform.e))

    def cells_of(self, easting: np.ndarray, northing: np.ndarray) -> np.ndarray:
        """Flat cell index of map points (``row * cols + col``), -1 outside the grid or NaN."""
        t = self.transform
        with np.errstate(invalid="ignore"):
            col = np.floor((np.asarray(easting) - t.c) / t.a)
            row = np.floor((np.asarray(northing) - t.f) / t.e)
        rows, cols = self.shape
        inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)  # False for NaN
        flat = np.full(col.shape, -1, dtype=np.int64)
        flat[inside] = row[inside].astype(np.int64) * cols + col[inside].astype(np.int64)
        return flat

    def add_points(self, cells: np.ndarray, labels: np.ndarray, weights: np.ndarray) -> int:
        """Add labelled evidence at flat cells (-1 and ignored labels skipped); returns pixels used."""
        cells = np.asarray(cells).ravel()
        labels = np.asarray(labels, dtype=np.uint8).ravel()
        weights = np.asarray(weights, dtype=np.float64).ravel()
        use = (cells >= 0) & ~self._ignored[labels] & (weights > 0)
        if not use.any():
            return 0
        keys = cells[use] * self.n_classes + labels[use]
        lo, hi = int(keys.min()), int(keys.max())
        flat = self.counts.reshape(-1)
        flat[lo : hi + 1] += np.bincount(keys - lo, weights[use], minlength=hi - lo + 1)
        used = int(use.sum())
        self.pixels += used
        return used

    def add_frame(
        self,
        labels: np.ndarray,
        depth: np.ndarray,
        camera: CameraModel,
        pose: CameraPose,
        confidence: np.ndarray | None = None,
    ) -> int:
        """Back-project one frame's labels (class-set ids) into the grid; returns pixels used.

        Args:
            labels: uint8 ``(H, W)`` class-set ids (refined labels); 255 and sky are skipped.
            depth: ``(H, W)`` the frame's depth (metres along the optical axis, 0 = no terrain).
            camera: the camera model.
            pose: the frame's camera pose (the one the depth was rendered from).
            confidence: the frame's confidence (probability, or uint8 x 255); None: 1.
        """
        labels = np.asarray(labels, dtype=np.uint8)
        heights = self.class_height[labels] if self.class_height.any() else None
        rays = _render_rays(camera, pose)
        pts = ground_points(depth, camera, pose, surface_height=heights, rays=rays)
        w = pixel_weights(
            depth,
            camera,
            pose,
            self.cell_area_m2,
            confidence,
            self.relief_m,
            self.resolution_power,
            rays,
        )
        used = self.add_points(self.cells_of(pts.easting, pts.northing), labels, w)
        self.frames += 1
        return used

    def merge(self, other: LandcoverEvidence) -> LandcoverEvidence:
        """Add another accumulator's evidence (same grid and class set) into this one."""
        if (other.shape, tuple(other.transform), other.class_set) != (
            self.shape,
            tuple(self.transform),
            self.class_set,
        ):
            raise ValueError("can only merge evidence on the same grid and class set")
        self.counts += other.counts
        self.frames += other.frames
        self.pixels += other.pixels
        return self

    def __iadd__(self, other: LandcoverEvidence) -> LandcoverEvidence:
        return self.merge(other)

    def total(self) -> np.ndarray:
        """Total weight per cell, ``(rows, cols)``."""
        return self.counts.sum(axis=1).reshape(self.shape)

    def seen(self) -> np.ndarray:
        """Cells with any evidence, bool ``(rows, cols)``."""
        return self.total() > 0

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The evidence as sparse arrays (cells with evidence only), for ``np.savez``."""
        nz = np.flatnonzero(self.counts.any(axis=1))
        return {
            "cells": nz,
            "counts": self.counts[nz],
            "shape": np.asarray(self.shape),
            "transform": np.asarray(tuple(self.transform)[:6]),
            "class_set": np.asarray(self.class_set),
            "frames_pixels": np.asarray([self.frames, self.pixels]),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> LandcoverEvidence:
        """Inverse of :meth:`to_arrays`."""
        shape = tuple(int(x) for x in arrays["shape"])
        ev = cls(
            (shape[0], shape[1]), Affine(*arrays["transform"].tolist()), str(arrays["class_set"])
        )
        ev.counts[arrays["cells"]] = arrays["counts"]
        ev.frames, ev.pixels = (int(x) for x in arrays["frames_pixels"])
        return ev


def evidence_from_outputs(
    evidence: LandcoverEvidence,
    labeler: FrameLabeler,
    layout: OutputLayout,
    trajectory: str,
    frames: list[Frame],
    poses: list[FramePose],
) -> int:
    """Add finished frames' written labels and confidence to ``evidence``; returns frames added.

    The labels (``labels/<stem>.png``) and confidence maps are read back from a run's outputs;
    the depth, which a run does not store, is rendered again from the frame's pose (the
    projection only, no refinement), so a rerun recomputes the evidence of reused frames from
    their records. Frames without complete outputs (failed) are skipped.
    """
    from autoseg.outputs.labels import read_label_png, read_png_gray

    added = 0
    for frame, pose in zip(frames, poses, strict=True):
        if not (layout.record(trajectory, frame.stem).exists() and layout.frame_complete(
            trajectory, frame.stem
        )):  # fmt: skip
            continue
        labels = read_label_png(layout.labels(trajectory, frame.stem))
        confidence = read_png_gray(layout.confidence(trajectory, frame.stem))
        depth = labeler.render(pose).depth
        cam_pose = labeler.camera_pose(pose)
        evidence.add_frame(labels, depth, labeler.camera, cam_pose, confidence)
        added += 1
    return added
