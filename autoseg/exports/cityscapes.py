"""Cityscapes export: ``leftImg8bit/`` + ``gtFine/`` in split folders, one "city" per trajectory.

Layout of ``dest`` (what ``torchvision.datasets.Cityscapes(dest, split, mode="fine",
target_type=["semantic", "color"])`` reads)::

    leftImg8bit/<split>/<trajectory>/<trajectory>_<stem>_leftImg8bit.png   8-bit thermal frame
    gtFine/<split>/<trajectory>/<trajectory>_<stem>_gtFine_labelIds.png    class ids, 255 ignore
    gtFine/<split>/<trajectory>/<trajectory>_<stem>_gtFine_color.png       class colours (RGB)
    classes.json                                                           id, name, colour
    manifest.json, splits/<split>.txt                                       as the manifest export

The ``labelIds`` pixel values are the run's class ids as they are (no Cityscapes id remapping),
255 where the label is unknown: use them as train ids with ``ignore_index=255``. The thermal frame
goes through the labelling's own preprocessing (2-98 percentile rescale, CLAHE). Frames a split
file leaves out of every split are not exported.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from PIL import Image

from autoseg.exports._run import RunOutputs, atomic_dir, read_run, thermal8
from autoseg.exports.manifest import DEFAULT_RATIOS, manifest, write_split_lists
from autoseg.outputs import colorize, read_label_png, write_json


def stem_prefix(trajectory: str, stem: str) -> str:
    """The Cityscapes file prefix of a frame: ``<trajectory>_<stem>``."""
    return f"{trajectory}_{stem}"


def export_cityscapes(
    out_dir: str | Path,
    dest: str | Path,
    *,
    campaign: str | Path | None = None,
    ratios: str | Sequence[float] = DEFAULT_RATIOS,
    seed: int = 0,
    split_files: Mapping[str, str | Path] | None = None,
    overwrite: bool = False,
    run: RunOutputs | None = None,
) -> Path:
    """Write a run in the Cityscapes layout (see module docstring).

    Args:
        out_dir: the output folder of ``autoseg run``.
        dest: the folder to create.
        campaign: the campaign the run labelled (default: the one ``run.json`` names); needed
            for the thermal frames.
        ratios: train, val, test shares of the trajectories (see the manifest export).
        seed: the seed of the deterministic trajectory order.
        split_files: ``{split: file}``; when given, the split comes from the files.
        overwrite: replace an existing ``dest``.
        run: the run, already read.

    Returns:
        ``dest``.
    """
    run = run or read_run(out_dir, campaign=campaign)
    data = manifest(run, ratios=ratios, seed=seed, split_files=split_files)
    split_of = {f"{f['trajectory']}/{f['stem']}": f["split"] for f in data["frames"]}
    with atomic_dir(dest, overwrite=overwrite) as tmp:
        for frame in run.frames:
            split = split_of[frame.key]
            if split is None:
                continue
            prefix = stem_prefix(frame.trajectory, frame.stem)
            img_dir = tmp / "leftImg8bit" / split / frame.trajectory
            gt_dir = tmp / "gtFine" / split / frame.trajectory
            img_dir.mkdir(parents=True, exist_ok=True)
            gt_dir.mkdir(parents=True, exist_ok=True)
            labels = read_label_png(frame.labels)
            Image.fromarray(thermal8(run.thermal(frame))).save(
                img_dir / f"{prefix}_leftImg8bit.png"
            )
            Image.fromarray(labels).save(gt_dir / f"{prefix}_gtFine_labelIds.png")
            Image.fromarray(colorize(labels, run.scheme)).save(
                gt_dir / f"{prefix}_gtFine_color.png"
            )
        write_json(
            tmp / "classes.json",
            {
                "scheme": run.scheme.name,
                "ignore_id": 255,
                "classes": [
                    {"id": i, "name": n, "color": list(c)}
                    for i, n, c in zip(
                        run.scheme.ids, run.scheme.names, run.scheme.colors, strict=True
                    )
                ],
            },
        )
        write_json(tmp / "manifest.json", data)
        write_split_lists(tmp / "splits", data["frames"])
    return Path(dest)
