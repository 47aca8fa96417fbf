"""A campaign folder: ``campaign.yaml`` plus its trajectories, its geoid, and the hash of its manifest."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from autoseg.campaign.trajectory import Trajectory, read_trajectory
from autoseg.config import (
    CampaignConfig,
    CampaignError,
    load_config,
)
from autoseg.geo.datum import DEFAULT_GEOID_GRID, GeoidGrid, GeoidGridError


@dataclass
class Campaign:
    """A campaign folder: ``campaign.yaml`` plus ``trajectories/<id>/``."""

    root: Path
    config: CampaignConfig
    trajectories: list[Trajectory]

    def vertical_datum(self) -> dict[str, object]:
        """How pose heights become orthometric, for the run record (names the geoid grid)."""
        poses = self.config.poses
        out: dict[str, object] = {"altitude": poses.altitude}
        if poses.altitude == "ellipsoid":
            if poses.geoid_height_m is not None:
                out.update(geoid="campaign geoid_height_m", geoid_height_m=poses.geoid_height_m)
            else:
                grid = campaign_geoid(self.config, self.root)
                assert grid is not None  # ellipsoid without geoid_height_m always has one
                out.update(grid.describe())
        elif poses.altitude == "above_takeoff":
            out["geoid"] = "none: the DEM elevation under each trajectory's first pose is added"
        else:
            out["geoid"] = "none: heights are in the DEM's vertical datum"
        return out

    def resolve(self, relative: str) -> str:
        """A path from ``campaign.yaml`` made absolute (URLs are left alone)."""
        if "://" in relative or relative.startswith("/vsi"):
            return relative
        return str((self.root / relative).resolve())

    @property
    def frame_count(self) -> int:
        """Frames that will be processed."""
        return sum(len(t.frames) for t in self.trajectories)


def campaign_root(path: str | Path) -> Path:
    """The campaign folder of ``path`` (the folder itself or its ``campaign.yaml``)."""
    path = Path(path).resolve()
    return path.parent if path.is_file() else path


def campaign_geoid(config: CampaignConfig, root: Path) -> GeoidGrid | None:
    """The geoid grid of a campaign: needed for ellipsoidal heights without ``geoid_height_m``.

    ``poses.geoid_grid`` (a file name looked for in the campaign folder then PROJ's folders, or a
    path relative to the campaign), else EGM96 (:data:`~autoseg.geo.datum.DEFAULT_GEOID_GRID`).

    Raises:
        CampaignError: the grid cannot be found (the message says where it looked and the fix).
    """
    poses = config.poses
    if poses.altitude != "ellipsoid" or poses.geoid_height_m is not None:
        return None
    try:
        return GeoidGrid.find(poses.geoid_grid or DEFAULT_GEOID_GRID, base=root)
    except GeoidGridError as e:
        raise CampaignError(f"{root / 'campaign.yaml'}: poses.geoid_grid: {e}") from None


def load_campaign(root: str | Path, trajectories: list[str] | None = None) -> Campaign:
    """Read and validate a campaign folder (configuration, every trajectory, every pose log)."""
    root = campaign_root(root)
    config = load_config(root)
    traj_root = root / "trajectories"
    if not traj_root.is_dir():
        raise CampaignError(f"{traj_root} is missing; put each flight in trajectories/<id>/")
    ids = sorted(p.name for p in traj_root.iterdir() if p.is_dir())
    if trajectories:
        unknown = sorted(set(trajectories) - set(ids))
        if unknown:
            raise CampaignError(f"unknown trajectories {unknown}; the campaign has {ids}")
        ids = [i for i in ids if i in trajectories]
    if not ids:
        raise CampaignError(f"{traj_root} holds no trajectory folders")
    geoid = campaign_geoid(config, root)  # a missing grid fails here, before any work
    from autoseg.storage.campaigns import remote_of

    remote = remote_of(root)  # a campaign staged from a store: frames are its objects
    trajs = [
        read_trajectory(
            traj_root / i,
            config.poses.time_offset_s,
            max_gap_s=config.poses.max_gap_s,
            campaign=root,
            gimbal_frame=config.gimbal.frame,
            remote=remote,
        )
        for i in ids
    ]
    for t in trajs:
        t.geoid = geoid
    return Campaign(root, config, trajs)


def manifest_hash(root: str | Path) -> str:
    """Content hash of a campaign's manifest (campaign.yaml, frames.csv, poses.csv, gimbal.csv)."""
    root = campaign_root(root)
    digest = hashlib.sha256()
    files = [root / "campaign.yaml", *sorted((root / "trajectories").glob("*/frames.csv"))]
    files += sorted((root / "trajectories").glob("*/poses.csv"))
    files += sorted((root / "trajectories").glob("*/gimbal.csv"))
    for f in files:
        digest.update(str(f.relative_to(root)).encode())
        digest.update(f.read_bytes())
    return digest.hexdigest()
