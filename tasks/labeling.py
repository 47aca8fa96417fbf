"""Prefect task: label a batch of frames of one trajectory (projection + refinement + outputs)."""

from __future__ import annotations

from pathlib import Path

from prefect import get_run_logger, task
from prefect.cache_policies import NO_CACHE

from autoseg.layout import OutputLayout
from autoseg.pipeline import (
    FrameLabeler,
    LabelSettings,
    campaign_labeler,
    frame_files,
    frame_poses,
    label_frames,
)
from autoseg.results import FrameOutcome
from autoseg.storage.outputs import publish_files
from autoseg_tasks import runtime


def _finished(out_dir: str, outcome: FrameOutcome) -> None:
    """Count a frame; a store's OUT gets the frame's files now (its record last)."""
    runtime.Progress.advance(1, f"{outcome.trajectory}/{outcome.stem} {outcome.status}")
    if outcome.status == "done":
        out = Path(out_dir)
        publish_files(out, frame_files(OutputLayout(out), outcome.trajectory, outcome.stem))


@task(name="label-frames", cache_policy=NO_CACHE, retries=0)
def label_batch_task(
    campaign_dir: str,
    trajectory_id: str,
    frame_indices: list[int],
    out_dir: str,
    terrain_dir: str,
    settings: LabelSettings,
    fingerprint: str,
) -> list[FrameOutcome]:
    """Label the frames ``frame_indices`` of a trajectory; returns one outcome per frame.

    Finished frames (same settings fingerprint) are reused; a failing frame is reported in its
    outcome and does not fail the task.
    """
    logger = get_run_logger()
    camp = runtime.campaign(campaign_dir)
    trajectory = next(t for t in camp.trajectories if t.id == trajectory_id)
    by_index = {f.index: f for f in trajectory.frames}
    frames = [by_index[i] for i in frame_indices]
    terrain, meta = runtime.terrain(terrain_dir)
    label_settings = settings
    key = f"{campaign_dir}|{terrain_dir}|{fingerprint}"

    def build() -> FrameLabeler:
        return campaign_labeler(camp, terrain, meta["landcover_scheme"], label_settings)

    labeler = runtime.LABELERS.get(key, build)
    poses = frame_poses(camp, trajectory, frames, terrain)
    truth_lut = (
        camp.config.labels.lookup_table(label_settings.class_set) if camp.config.labels else None
    )
    outcomes = label_frames(
        labeler,
        trajectory_id,
        frames,
        poses,
        OutputLayout(Path(out_dir)),
        truth_lut=truth_lut,
        fingerprint=fingerprint,
        on_frame=lambda o: _finished(out_dir, o),
    )
    for o in outcomes:
        if o.status == "failed":
            logger.warning("frame %s/%s failed: %s", o.trajectory, o.stem, o.reason)
    return outcomes
