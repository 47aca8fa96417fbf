"""Training data: a run's (or a campaign's) frames and label images, split by trajectory.

A *dataset* is one of

* the output folder of ``autoseg run`` (it holds ``run.json``): its refined labels
  (``<trajectory>/labels/<stem>.png``) are the *generated* labels, its campaign's
  ``trajectories/<id>/labels/<stem>.png`` the *truth*;
* a manifest export (``autoseg export OUT -f manifest``; the folder holds ``manifest.json``): the
  run it names, split as the manifest says;
* a campaign folder (``campaign.yaml``): ground truth only.

Splits are by trajectory, as in :mod:`autoseg.exports.manifest` (frames of one flight are
correlated, a flight is in one split): named trajectories (``test=["t03"]``), split files (one
trajectory or ``<trajectory>/<stem>`` a line), the manifest's split, or the trajectory-hash
deal of :func:`autoseg.exports.manifest.split_trajectories`. The test split is scored against
ground truth whenever the campaign has it, whatever the training labels are (the paper's
protocol); train and val use the chosen labels (a user training on generated labels has no truth
to validate on).

Reading and splitting need no torch; :mod:`autoseg.train.dataset` turns the samples into a torch
``Dataset`` (and re-exports every name here).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autoseg import classes
from autoseg.errors import AutosegError

SPLITS = ("train", "val", "test")
LABEL_SOURCES = ("generated", "truth")
DEFAULT_RATIOS = (0.7, 0.15, 0.15)


class DatasetError(AutosegError, ValueError):
    """The dataset cannot be read or split as asked (the message names the fix)."""


@dataclass(frozen=True, eq=False)
class Sample:
    """One training frame.

    Attributes:
        trajectory: the trajectory id.
        stem: the frame's stem.
        thermal: the raw thermal frame.
        labels: the label PNG (ids of the scheme ``lut`` maps from).
        lut: 256-entry uint8 table from the label PNG's ids to the training class set.
    """

    trajectory: str
    stem: str
    thermal: Path
    labels: Path
    lut: np.ndarray = field(repr=False)

    @property
    def key(self) -> str:
        """``<trajectory>/<stem>``."""
        return f"{self.trajectory}/{self.stem}"


@dataclass(frozen=True)
class TrainingData:
    """A dataset read and split.

    Attributes:
        root: the dataset folder given.
        class_set: the class set trained on (``cm6``, ``cm5``, ``cm3``).
        labels: ``generated`` or ``truth``: what train and val use.
        splits: ``{split: samples}`` for ``train``, ``val``, ``test``.
        test_labels: what the test split is scored against (``truth`` when the campaign has it).
        split_method: how the split was made (for the record).
    """

    root: Path
    class_set: str
    labels: str
    splits: dict[str, list[Sample]]
    test_labels: str
    split_method: dict[str, Any]

    def trajectories(self, split: str) -> list[str]:
        """Sorted trajectory ids of ``split``."""
        return sorted({s.trajectory for s in self.splits[split]})

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary: class set, label sources, trajectories and frames per split."""
        return {
            "dataset": str(self.root),
            "class_set": self.class_set,
            "labels": self.labels,
            "test_labels": self.test_labels,
            "split": self.split_method,
            "trajectories": {s: self.trajectories(s) for s in SPLITS},
            "frames": {s: len(self.splits[s]) for s in SPLITS},
        }


@dataclass(frozen=True)
class _Frame:
    trajectory: str
    stem: str
    thermal: Path | None
    generated: Path | None
    truth: Path | None


def _campaign_frames(campaign: Path) -> tuple[dict[tuple[str, str], tuple[Path, Path | None]], Any]:
    from autoseg.campaign import load_campaign
    from autoseg.config import CampaignError

    try:
        camp = load_campaign(campaign)
    except CampaignError as exc:
        raise DatasetError(str(exc)) from exc
    out = {(t.id, f.stem): (f.path, f.label_path) for t in camp.trajectories for f in t.frames}
    return out, camp.config.labels


def _read_source(
    root: Path, campaign: Path | None
) -> tuple[list[_Frame], str | None, Any, dict[str, str | None] | None]:
    """Frames, the run's class set, the campaign's labels config, and a manifest's splits."""
    manifest_splits: dict[str, str | None] | None = None
    if (root / "manifest.json").is_file():
        data = json.loads((root / "manifest.json").read_text())
        manifest_splits = {f"{f['trajectory']}/{f['stem']}": f["split"] for f in data["frames"]}
        run_root = Path(data["run"])
        campaign = campaign or (Path(data["campaign"]) if data.get("campaign") else None)
        root = run_root
    if (root / "run.json").is_file():
        from autoseg.exports import read_run
        from autoseg.exports._run import ExportError

        try:
            run = read_run(root, campaign=campaign)
        except ExportError as exc:
            raise DatasetError(str(exc)) from exc
        truth: dict[tuple[str, str], tuple[Path, Path | None]] = {}
        config = None
        if run.campaign is not None:
            truth, config = _campaign_frames(run.campaign)
        frames = [
            _Frame(
                f.trajectory,
                f.stem,
                f.thermal,
                f.labels,
                truth.get((f.trajectory, f.stem), (None, None))[1],
            )
            for f in run.frames
        ]
        return frames, run.scheme.name, config, manifest_splits
    if (root / "campaign.yaml").is_file():
        by_key, config = _campaign_frames(root)
        frames = [_Frame(t, s, th, None, lab) for (t, s), (th, lab) in sorted(by_key.items())]
        return frames, None, config, manifest_splits
    raise DatasetError(
        f"{root} is not a dataset: pass the output folder of `autoseg run` (run.json), a manifest "
        "export (manifest.json) or a campaign folder (campaign.yaml)"
    )


def _split_file_entries(path: Path) -> list[tuple[str, str | None]]:
    if not path.is_file():
        raise DatasetError(f"{path}: no such split file")
    out: list[tuple[str, str | None]] = []
    for line in path.read_text().splitlines():
        item = line.split(",")[0].strip()
        if not item or item.startswith("#"):
            continue
        parts = item.split("/")
        out.append(
            (parts[0], None)
            if len(parts) == 1
            else (parts[-3 if len(parts) > 2 else 0], Path(parts[-1]).stem)
        )
    return out


def _from_files(
    keys: Sequence[tuple[str, str]], split_files: Mapping[str, str | Path]
) -> dict[str, str | None]:
    out: dict[str, str | None] = {f"{t}/{s}": None for t, s in keys}
    for split, path in split_files.items():
        entries = _split_file_entries(Path(path))
        whole = {t for t, s in entries if s is None}
        single = {(t, s) for t, s in entries if s is not None}
        for t, s in keys:
            if t in whole or (t, s) in single:
                if out[f"{t}/{s}"] not in (None, split):
                    raise DatasetError(f"frame {t}/{s} is in two split files ({path})")
                out[f"{t}/{s}"] = split
    return out


def _from_names(
    keys: Sequence[tuple[str, str]], named: Mapping[str, Sequence[str]]
) -> dict[str, str | None]:
    trajs = sorted({t for t, _ in keys})
    by_traj: dict[str, str] = {}
    for split, names in named.items():
        for t in names:
            if t not in trajs:
                raise DatasetError(f"unknown trajectory {t!r} for {split}; the dataset has {trajs}")
            if by_traj.get(t, split) != split:
                raise DatasetError(f"trajectory {t!r} is named for {by_traj[t]} and {split}")
            by_traj[t] = split
    return {f"{t}/{s}": by_traj.get(t, "train") for t, s in keys}


def assign_splits(
    keys: Sequence[tuple[str, str]],
    *,
    ratios: Sequence[float] = DEFAULT_RATIOS,
    seed: int = 0,
    named: Mapping[str, Sequence[str]] | None = None,
    split_files: Mapping[str, str | Path] | None = None,
    manifest: Mapping[str, str | None] | None = None,
) -> tuple[dict[str, str | None], dict[str, Any]]:
    """``{"<trajectory>/<stem>": split or None}`` for frames ``keys`` and how it was made.

    Precedence: ``split_files`` (frames no file names: ``None``, left out), then ``named``
    trajectories (``{"test": ["t03"]}``: the trajectories not named go to ``train``), then a
    manifest's splits, then the trajectory-hash deal of
    :func:`autoseg.exports.manifest.split_trajectories` by ``ratios`` and ``seed``.

    Raises:
        DatasetError: an unknown split name, an unknown trajectory, a frame in two splits.
    """
    from autoseg.exports.manifest import split_trajectories

    for given in (split_files or {}, named or {}):
        unknown = sorted(set(given) - set(SPLITS))
        if unknown:
            raise DatasetError(f"unknown split names {unknown}; use {list(SPLITS)}")
    if split_files:
        files = {k: str(v) for k, v in split_files.items()}
        return _from_files(keys, split_files), {"method": "files", "files": files}
    if named:
        how: dict[str, Any] = {"method": "named", **{k: list(v) for k, v in named.items()}}
        return _from_names(keys, named), how
    if manifest is not None:
        return {f"{t}/{s}": manifest.get(f"{t}/{s}") for t, s in keys}, {"method": "manifest"}
    deal = split_trajectories(sorted({t for t, _ in keys}), ratios, seed=seed)
    how = {"method": "trajectory-hash", "ratios": [float(r) for r in ratios], "seed": int(seed)}
    return {f"{t}/{s}": deal[t] for t, s in keys}, how


def load_training_data(
    dataset: str | Path,
    *,
    labels: str = "generated",
    campaign: str | Path | None = None,
    class_set: str | None = None,
    ratios: Sequence[float] = DEFAULT_RATIOS,
    seed: int = 0,
    named: Mapping[str, Sequence[str]] | None = None,
    split_files: Mapping[str, str | Path] | None = None,
) -> TrainingData:
    """Read ``dataset`` (see the module docstring) and split it by trajectory.

    Args:
        dataset: a run's output folder, a manifest export, or a campaign folder.
        labels: ``generated`` (the run's refined labels) or ``truth`` (the campaign's labels).
        campaign: the campaign folder, where ``run.json`` does not name it correctly.
        class_set: the class set to train on (default: the run's, else ``cm6``). Labels of a
            finer set are mapped (``cm6 -> cm3``); a coarser run cannot train a finer set.
        ratios: train, val, test shares of the trajectories (see :func:`assign_splits`).
        seed: the seed of the trajectory-hash deal.
        named: ``{split: [trajectory, ...]}``; trajectories not named go to ``train``.
        split_files: ``{split: file}`` (one trajectory or ``<trajectory>/<stem>`` a line).

    Raises:
        DatasetError: not a dataset, no frames with the asked labels, an empty train split.
    """
    if labels not in LABEL_SOURCES:
        raise DatasetError(f"labels must be one of {list(LABEL_SOURCES)}, got {labels!r}")
    root = Path(dataset)
    frames, run_set, config, manifest = _read_source(root, Path(campaign) if campaign else None)
    target = class_set or run_set or "cm6"
    if target not in classes.class_sets():
        raise DatasetError(f"class set {target!r} is not one of {classes.class_sets()}")
    if labels == "generated" and run_set is None:
        raise DatasetError(
            f"{root} holds no generated labels (a campaign folder): pass the output folder of "
            "`autoseg run`, or --labels truth"
        )
    try:
        gen_lut = classes.lookup_table(run_set, target) if run_set else None
        truth_lut = config.lookup_table(target) if config is not None else None
    except KeyError as exc:
        raise DatasetError(f"cannot map the labels to {target}: {exc}") from exc
    has_truth = truth_lut is not None and any(f.truth is not None for f in frames)
    if labels == "truth" and not has_truth:
        raise DatasetError(f"{root}: the campaign has no ground truth labels (labels/<stem>.png)")
    frames = [f for f in frames if f.thermal is not None]
    keys = [(f.trajectory, f.stem) for f in frames]
    split_of, how = assign_splits(
        keys, ratios=ratios, seed=seed, named=named, split_files=split_files, manifest=manifest
    )
    splits: dict[str, list[Sample]] = {s: [] for s in SPLITS}
    for f in frames:
        split = split_of[f"{f.trajectory}/{f.stem}"]
        if split is None:
            continue
        use = "truth" if (split == "test" and has_truth) or labels == "truth" else "generated"
        path, lut = (f.truth, truth_lut) if use == "truth" else (f.generated, gen_lut)
        if path is None or lut is None or f.thermal is None:
            continue
        splits[split].append(Sample(f.trajectory, f.stem, f.thermal, path, lut))
    if not splits["train"]:
        raise DatasetError(
            f"{root}: the train split is empty ({how}); name the test trajectories (--test) or "
            "change the ratios"
        )
    return TrainingData(
        root=root,
        class_set=target,
        labels=labels,
        splits=splits,
        test_labels="truth" if has_truth else labels,
        split_method=how,
    )
