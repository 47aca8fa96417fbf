"""Prefect task: label a batch of frames of one trajectory (projection + refinement + outputs)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
from prefect import get_run_logger, task
from prefect.cache_policies import NO_CACHE

from autoseg.layout import OutputLayout
from autoseg.pipeline import (
    FrameLabeler,
    LabelSettings,
    camera_from_config,
    label_frames,
    mesh_spec_from_config,
)
from autoseg.site import campaign_map_frame
from tasks import runtime


def frame_poses_for(camp, trajectory, frames, terrain):
    """Orthometric frame poses of ``frames`` (datum handled as campaign.yaml says)."""
    cfg = camp.config.poses
    map_frame = campaign_map_frame(camp)

    def dem_height(lat: float, lon: float) -> float:
        e, n = map_frame.to_map(np.array([lat]), np.array([lon]))
        return float(terrain.sample_height(e, n)[0])

    return trajectory.frame_poses(
        frames, cfg.altitude, geoid_height_m=cfg.geoid_height_m, dem_height=dem_height
    )


@task(name="label-frames", cache_policy=NO_CACHE, retries=0)
def label_batch_task(
    campaign_dir: str,
    trajectory_id: str,
    frame_indices: list[int],
    out_dir: str,
    terrain_dir: str,
    settings: dict,
    fingerprint: str,
) -> list[dict]:
    """Label the frames ``frame_indices`` of a trajectory; returns one outcome dict per frame.

    Finished frames (same settings fingerprint) are reused; a failing frame is reported in its
    outcome and does not fail the task.
    """
    logger = get_run_logger()
    camp = runtime.campaign(campaign_dir)
    trajectory = next(t for t in camp.trajectories if t.id == trajectory_id)
    by_index = {f.index: f for f in trajectory.frames}
    frames = [by_index[i] for i in frame_indices]
    terrain, meta = runtime.terrain(terrain_dir)
    label_settings = LabelSettings(**settings)
    key = f"{campaign_dir}|{terrain_dir}|{fingerprint}"

    def build() -> FrameLabeler:
        camera, mount = camera_from_config(camp.config)
        return FrameLabeler(
            terrain,
            camera,
            mount,
            campaign_map_frame(camp),
            landcover_scheme=meta["landcover_scheme"],
            settings=label_settings,
            mesh_spec=mesh_spec_from_config(camp.config),
        )

    labeler = runtime.LABELERS.get(key, build)
    poses = frame_poses_for(camp, trajectory, frames, terrain)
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
        on_frame=lambda o: runtime.Progress.advance(1, f"{o.trajectory}/{o.stem} {o.status}"),
    )
    for o in outcomes:
        if o.status == "failed":
            logger.warning("frame %s/%s failed: %s", o.trajectory, o.stem, o.reason)
    return [asdict(o) for o in outcomes]
