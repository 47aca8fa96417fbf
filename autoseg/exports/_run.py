"""What every export reads: a run's label images, its class set and its campaign, and atomic folders.

An export never changes the run it reads. It writes its whole result into a temporary folder beside
``dest`` and renames it to ``dest`` only once complete (:func:`atomic_dir`), so a reader never
sees half an export and a failed export leaves nothing behind.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autoseg import classes
from autoseg.classes import ClassScheme
from autoseg.errors import AutosegError
from autoseg.layout import OutputLayout
from autoseg.outputs.atomic import atomic_folder
from autoseg.result_files import MetricsError, read_run_record
from autoseg.results import RunRecord


class ExportError(AutosegError, ValueError):
    """An export cannot be made from what was given (missing run, campaign, existing dest...)."""


@dataclass(frozen=True)
class ExportFrame:
    """One labelled frame of a run.

    Attributes:
        trajectory: the trajectory id.
        stem: the frame's stem (file name without extension).
        labels: the refined label PNG (class ids, 255 unknown).
        thermal: the raw thermal frame in the campaign, or None when the campaign is not found.
        index: the frame's position in its trajectory (0-based), or None without the campaign.
    """

    trajectory: str
    stem: str
    labels: Path
    thermal: Path | None = None
    index: int | None = None

    @property
    def key(self) -> str:
        """``<trajectory>/<stem>``: unique within a run."""
        return f"{self.trajectory}/{self.stem}"


@dataclass(frozen=True)
class RunOutputs:
    """A finished campaign run, as the exports see it."""

    root: Path
    scheme: ClassScheme
    frames: tuple[ExportFrame, ...]
    campaign: Path | None
    terrain: Path | None

    @property
    def trajectories(self) -> list[str]:
        """Trajectory ids, sorted."""
        return sorted({f.trajectory for f in self.frames})

    def thermal(self, frame: ExportFrame) -> Path:
        """The raw thermal frame of ``frame``, or an :class:`ExportError` saying how to fix it."""
        if frame.thermal is None:
            raise ExportError(
                f"the thermal frame of {frame.key} is not found: the run's campaign "
                f"({self.campaign}) is missing or has no such frame; pass campaign=... "
                "(--campaign) pointing at the campaign folder the run labelled"
            )
        return frame.thermal


def _scheme_of(root: Path, record: RunRecord) -> ClassScheme:
    name = record.settings.class_set
    if not name:
        for path in sorted(root.glob("*/labels/classes.json")):
            name = json.loads(path.read_text()).get("scheme")
            break
    if not name:
        raise ExportError(
            f"{root}: cannot tell the run's class set (no settings.class_set in run.json, no "
            "labels/classes.json); is this the output folder of `autoseg run`?"
        )
    return classes.scheme(str(name))


def read_run(out_dir: str | Path, *, campaign: str | Path | None = None) -> RunOutputs:  # noqa: C901 (run.json, the campaign, the label folders: one pass, one error each)
    """Read the output folder of ``autoseg run`` (see :mod:`autoseg.layout`).

    Args:
        out_dir: the run's ``--out`` folder.
        campaign: the campaign folder the run labelled (default: ``campaign`` of ``run.json``);
            needed for the thermal frames and the poses.

    Raises:
        ExportError: not a run folder, or a run without any label image.
    """
    root = Path(out_dir)
    layout = OutputLayout(root)
    if not layout.run_record.is_file():
        raise ExportError(
            f"{root} is not the output folder of a campaign run (no run.json); pass the --out "
            "folder of `autoseg run`"
        )
    try:
        record = read_run_record(layout.run_record)
    except MetricsError as exc:
        raise ExportError(str(exc)) from exc
    scheme = _scheme_of(root, record)
    camp_path = Path(campaign) if campaign is not None else None
    if camp_path is None and record.campaign:
        camp_path = Path(record.campaign)
    if camp_path is not None and not (camp_path / "campaign.yaml").is_file():
        if campaign is not None:
            raise ExportError(f"{camp_path}: no campaign.yaml; pass the campaign folder")
        camp_path = None
    by_key: dict[tuple[str, str], tuple[Path, int]] = {}
    if camp_path is not None:
        from autoseg.campaign import load_campaign

        for traj in load_campaign(camp_path).trajectories:
            for i, fr in enumerate(traj.frames):
                by_key[(traj.id, fr.stem)] = (fr.path, i)
    frames = []
    for labels_dir in sorted(p for p in root.glob("*/labels") if p.is_dir()):
        traj_id = labels_dir.parent.name
        for png in sorted(labels_dir.glob("*.png")):
            thermal, index = by_key.get((traj_id, png.stem), (None, None))
            frames.append(ExportFrame(traj_id, png.stem, png, thermal, index))
    if not frames:
        raise ExportError(
            f"{root}: no label images (<trajectory>/labels/<stem>.png); the run labelled nothing "
            "yet, or this is not its output folder"
        )
    terrain = Path(record.terrain) if record.terrain else None
    return RunOutputs(root, scheme, tuple(frames), camp_path, terrain)


def thermal8(path: Path) -> np.ndarray:
    """The frame at ``path`` preprocessed to uint8 as the labelling saw it (percentiles + CLAHE)."""
    from autoseg.thermal import preprocess, read_frame

    return preprocess(read_frame(path))


@contextmanager
def atomic_dir(dest: str | Path, *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder beside ``dest``; on success rename it to ``dest``.

    Args:
        dest: the folder to create.
        overwrite: replace an existing ``dest`` (removed only once the new one is complete).

    Raises:
        ExportError: ``dest`` exists and ``overwrite`` is False.
    """
    dest = Path(dest)
    if dest.exists() and not overwrite:
        raise ExportError(f"{dest} already exists; remove it or choose another --dest")
    with atomic_folder(dest) as tmp:
        yield tmp


def class_pixel_counts(labels: np.ndarray) -> dict[int, int]:
    """``{class id: pixels}`` of a label image (255 = unknown included), for round-trip checks."""
    counts = np.bincount(np.asarray(labels, dtype=np.uint8).ravel(), minlength=256)
    return {int(i): int(c) for i, c in enumerate(counts) if c}
