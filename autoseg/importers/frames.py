"""A folder of thermal frames, checked once for every importer (one camera, one channel)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from autoseg.importers._campaign import ImportedFrame, ImportInputError

FRAME_SUFFIXES = (".png", ".tif", ".tiff")


def read_size(path: Path) -> tuple[int, int, np.dtype]:
    """``(width, height, dtype)`` of a one-channel frame; an error naming the file otherwise."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ImportInputError(f"{path}: cannot be read as an image (PNG or TIFF expected)")
    if img.ndim != 2:
        raise ImportInputError(
            f"{path}: has {img.shape[2]} channels; thermal frames must be one channel "
            "(8- or 16-bit)"
        )
    return img.shape[1], img.shape[0], img.dtype


def frame_files(folder: Path, camera: dict[str, Any] | None = None) -> list[Path]:
    """Frames of ``folder`` in name order, all the camera's size and of one bit depth.

    A frame of another size or depth (a second camera in the folder) is an error naming it.
    """
    if not folder.is_dir():
        raise ImportInputError(f"{folder}: no such frames folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in FRAME_SUFFIXES)
    if not files:
        raise ImportInputError(f"{folder}: holds no PNG or TIFF frames")
    first = read_size(files[0])
    want = (camera["width"], camera["height"]) if camera else first[:2]
    for f in files:
        w, h, dtype = read_size(f)
        if (w, h) != tuple(want) or dtype != first[2]:
            raise ImportInputError(
                f"{f}: {w}x{h} {dtype}, but the camera is {want[0]}x{want[1]} {first[2]}; "
                "one camera per folder (move the other camera's frames out)"
            )
    return files


def read_frame_times(path: Path, files: list[Path]) -> dict[str, float]:
    """``frame,timestamp`` rows (frame: a file name of the folder) -> seconds per file name."""
    if not path.is_file():
        raise ImportInputError(f"{path}: no such frame-times CSV (columns frame,timestamp)")
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        if not reader.fieldnames or not {"frame", "timestamp"} <= set(reader.fieldnames):
            raise ImportInputError(f"{path}: needs the columns frame,timestamp")
        times: dict[str, float] = {}
        for line, row in enumerate(reader, start=2):
            try:
                times[Path(row["frame"]).name] = float(row["timestamp"])
            except (TypeError, ValueError):
                raise ImportInputError(f"{path}:{line}: timestamp is not a number") from None
    missing = [f.name for f in files if f.name not in times]
    if missing:
        raise ImportInputError(f"{path}: no time for frames {missing[:5]} ({len(missing)} in all)")
    return times


def frames_in_span(
    files: list[Path], frame_t: np.ndarray, t: np.ndarray, log: Path
) -> list[ImportedFrame]:
    """The frames at their times, every one inside the pose log's span ``t[0]..t[-1]``.

    Raises:
        ImportInputError: frames outside the span, the first five named with their times.
    """
    outside = [
        f"{f.name} ({ft:.3f} s)"
        for f, ft in zip(files, frame_t, strict=True)
        if not t[0] <= ft <= t[-1]
    ]
    if outside:
        raise ImportInputError(
            f"{len(outside)} frame(s) outside the log's pose span {t[0]:.3f}..{t[-1]:.3f} s "
            f"({log}): {outside[:5]}; check --clock-offset or the frame times"
        )
    return [ImportedFrame(f, float(ft)) for f, ft in zip(files, frame_t, strict=True)]
