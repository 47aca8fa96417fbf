"""Prefect task of the experiments: evaluate a group of cells that share one projection.

Per worker process the campaign, the prepared terrain and the subsampled frames (thermal
preprocessed, truth read) are loaded once; per thread one labeler (its GL context) is reused by
every cell with the same class set. A pose-error or time-offset cell renders its own poses; the
cells of the ``refiner`` kind with one class set form one group: each frame is rendered once and
refined by every refiner of the group.
"""

from __future__ import annotations

import dataclasses
import threading
from typing import Any

from prefect import get_run_logger, task
from prefect.cache_policies import NO_CACHE

from autoseg.experiments.evaluate import FrameData, evaluate_cell, load_frames, subsample
from autoseg.experiments.grid import Cell
from autoseg.experiments.perturb import FACTORS, frames_within, offset_trajectory, perturb_poses
from autoseg.experiments.variants import Variant, derive_raster, variant_config
from autoseg.pipeline import FrameLabeler, LabelSettings, campaign_labeler, frame_poses
from autoseg.refine.registry import make_refiner
from autoseg.site import area_of_interest, prepare_terrain
from autoseg_tasks import runtime

_FRAMES: dict[tuple[str, int, tuple[float, ...]], list[FrameData]] = {}
_FRAMES_LOCK = threading.Lock()


def experiment_frames(
    campaign_dir: str, frames_every: int, offsets: tuple[float, ...] = ()
) -> list[FrameData]:
    """The frames the experiment scores, read once per process (every trajectory, subsampled).

    With ``offsets`` only frames whose time plus every offset stays inside the pose log are kept,
    so every time-offset cell scores the same frames.
    """
    key = (campaign_dir, frames_every, offsets)
    with _FRAMES_LOCK:  # one reader; the others wait for its result
        if key not in _FRAMES:
            camp = runtime.campaign(campaign_dir)
            chosen = {}
            for t in camp.trajectories:
                frames = subsample(t, frames_every)
                chosen[t.id] = frames_within(t, frames, list(offsets)) if offsets else frames
            _FRAMES[key] = load_frames(camp, chosen)
        return _FRAMES[key]


@task(name="experiment-cells", cache_policy=NO_CACHE, retries=0)
def evaluate_cells_task(
    campaign_dir: str,
    terrain_dir: str,
    cells: list[Cell],
    frames_every: int = 1,
    refiner: str = "none",
    refiner_options: dict[str, Any] | None = None,
    offsets: list[float] | None = None,
) -> list[dict[str, Any]]:
    """Evaluate ``cells`` (one pose, one class set); returns one record per cell.

    A record: ``kind``, ``factor``, ``value``, ``seed``, ``class_set``, ``frames``, ``failed``
    and ``scores`` (``projected`` and ``refined`` mIoU; for the refiner kind ``refined`` is the
    cell's refiner).
    """
    logger = get_run_logger()
    first = cells[0]
    if any((c.kind, c.factor, c.value if c.kind != "refiner" else 0, c.seed, c.class_set)
           != (first.kind, first.factor, first.value if first.kind != "refiner" else 0,
               first.seed, first.class_set) for c in cells):  # fmt: skip
        raise ValueError("a group shares its pose and class set; only refiners may differ")
    camp = runtime.campaign(campaign_dir)
    terrain, meta = runtime.terrain(terrain_dir)
    options = dict(refiner_options or {})
    offset_grid = tuple(sorted(offsets or ())) if first.kind == "time-offset" else ()
    frames = experiment_frames(campaign_dir, frames_every, offset_grid)
    base_refiner = "none" if first.kind == "refiner" else refiner
    settings = LabelSettings(
        refiner=base_refiner,
        class_set=first.class_set,
        refiner_options={} if base_refiner == "none" else options,
    )
    key = f"experiment|{campaign_dir}|{terrain_dir}|{settings.fingerprint()}"

    def build() -> FrameLabeler:
        return campaign_labeler(camp, terrain, meta["landcover_scheme"], settings)

    labeler = runtime.LABELERS.get(key, build)
    by_id = {t.id: t for t in camp.trajectories}
    poses = []
    for tid in dict.fromkeys(fd.trajectory for fd in frames):
        mine = [fd.frame for fd in frames if fd.trajectory == tid]
        traj = by_id[tid]
        if first.kind == "time-offset":
            traj = offset_trajectory(traj, float(first.value))
        poses += frame_poses(camp, traj, mine, terrain)
    if first.factor in FACTORS:
        poses = perturb_poses(poses, first.factor, float(first.value), first.seed)
    assert camp.config.labels is not None  # checked by the flow
    lut = camp.config.labels.lookup_table(first.class_set)
    if first.kind == "refiner":
        refiners = {
            str(c.value): make_refiner(str(c.value), **({} if c.value == "none" else options))
            for c in cells
        }
    else:
        refiners = {"refined": labeler.refiner}
    score = evaluate_cell(labeler, frames, poses, lut, refiners)
    for reason in score.failed:
        logger.warning("%s: frame failed: %s", first.name, reason)
    miou = score.miou()
    records = []
    for c in cells:
        scores = (
            {"refined": miou[str(c.value)]}
            if c.kind == "refiner"
            else {"projected": miou["projected"], "refined": miou["refined"]}
        )
        records.append(
            {
                "kind": c.kind,
                "factor": c.factor,
                "value": c.value,
                "seed": c.seed,
                "class_set": c.class_set,
                "refiner": str(c.value) if c.kind == "refiner" else labeler.refiner.name,
                "frames": score.frames,
                "failed": len(score.failed),
                "scores": scores,
                "name": c.name,
            }
        )
    return records


@task(name="experiment-terrain", cache_policy=NO_CACHE, retries=0)
def variant_terrain_task(campaign_dir: str, variant: Variant) -> str:
    """The terrain of one ``resolution`` / ``elevation`` cell; returns its folder.

    The variant's raster is derived from files on disk (the 1 m truth or the campaign's cached
    layers) under ``<cache>/experiments``; the terrain is prepared from it like any campaign's
    (cached by its key: a rerun reads nothing again).
    """
    logger = get_run_logger()
    camp = runtime.campaign(campaign_dir)
    path = derive_raster(variant, runtime.cache_dir() / "experiments")
    config = variant_config(camp.config, variant, path)
    camp = dataclasses.replace(camp, config=config)
    folder = prepare_terrain(camp, runtime.cache_dir(), site=area_of_interest(camp))
    logger.info("%s %s: terrain %s (%s)", variant.layer, variant.name, folder.name, variant.label)
    return str(folder)
