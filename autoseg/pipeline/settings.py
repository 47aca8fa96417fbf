"""A run's settings (:class:`LabelSettings`); the camera, terrain window and poses of a campaign."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from autoseg.campaign import Campaign, Frame, FramePose, Trajectory
from autoseg.config import CampaignConfig
from autoseg.geo.camera import CameraModel, CameraMount
from autoseg.site import campaign_map_frame
from autoseg.terrain import MeshSpec, SemanticTerrain


@dataclass(frozen=True)
class LabelSettings:
    """What a run produces: the refiner and the class set of the labels.

    Attributes:
        refiner: a registered refiner, or ``auto`` (:func:`autoseg.refine.registry.resolve_refiner`).
        class_set: the class set of labels and metrics.
        refiner_options: keyword options of the refiner.
        safeguards: keep refiners from crossing the horizon or erasing a large projected class
            (:mod:`autoseg.refine.regions`); off only to measure what they would do.
        ignore_below: write 255 into the labels where the confidence is below this probability
            (``--ignore-below``); None keeps every label. Metrics are of the full labels.
    """

    refiner: str = "auto"
    class_set: str = "cm6"
    refiner_options: dict[str, Any] = field(default_factory=dict)
    safeguards: bool = True
    ignore_below: float | None = None

    def __post_init__(self) -> None:
        if self.ignore_below is not None and not 0.0 <= self.ignore_below <= 1.0:
            raise ValueError(
                f"ignore_below is a probability in [0, 1] (e.g. 0.6), got {self.ignore_below}"
            )

    def fingerprint(self, extra: str = "") -> str:
        """A short hash naming these settings (stored with every finished frame).

        It covers the settings, :func:`shipped_models_digest` (the CRF presets, the confidence
        model and the class schemes the package ships: an upgrade that changes one of them
        relabels the frames a rerun would otherwise reuse) and the contents of every file a
        refiner option names (``--option preset=my-preset.yaml``), so an edited file is a new
        setting too.
        """
        named = {k: _file_digest(v) for k, v in sorted(self.refiner_options.items()) if _is_file(v)}
        text = (
            json.dumps(asdict(self), sort_keys=True, default=str)
            + shipped_models_digest()
            + json.dumps(named, sort_keys=True)
            + extra
        )
        return hashlib.sha256(text.encode()).hexdigest()[:16]


_SHIPPED_MODELS = (
    ("autoseg.crf", "presets"),
    ("autoseg.data", "confidence.json"),
    ("autoseg.data", "classes.yaml"),
)


@cache
def shipped_models_digest() -> str:
    """SHA-256 over the package's files that decide a frame's outputs.

    Every CRF preset (``autoseg/crf/presets/*.yaml``), the confidence model and the class schemes.
    """
    digest = hashlib.sha256()
    for package, name in _SHIPPED_MODELS:
        node = resources.files(package).joinpath(name)
        files = sorted(node.iterdir(), key=lambda f: f.name) if node.is_dir() else [node]
        for f in files:
            digest.update(f"{package}/{name}/{f.name}\n".encode())
            digest.update(f.read_bytes())
    return digest.hexdigest()


def _is_file(value: object) -> bool:
    return isinstance(value, str | Path) and str(value) != "" and Path(value).is_file()


def _file_digest(value: str | Path) -> str:
    return hashlib.sha256(Path(value).read_bytes()).hexdigest()


def camera_from_config(config: CampaignConfig) -> tuple[CameraModel, CameraMount]:
    """The camera model and mount described by ``campaign.yaml``."""
    cam = config.camera
    model = CameraModel(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, cam.distortion)
    mount = CameraMount(cam.mount.quaternion_wxyz, cam.mount.translation_m)
    return model, mount


def mesh_spec_from_config(config: CampaignConfig) -> MeshSpec:
    """The terrain window and sampling of ``campaign.yaml`` (``terrain:``)."""
    t = config.terrain
    return MeshSpec(
        forward_m=t.forward_m,
        lateral_m=t.lateral_m,
        n_range=t.n_range,
        n_lateral=t.n_lateral,
        near_spacing_m=t.near_spacing_m,
    )


def frame_poses(
    campaign: Campaign, trajectory: Trajectory, frames: list[Frame], terrain: SemanticTerrain
) -> list[FramePose]:
    """Orthometric poses of ``frames``, the datum resolved as campaign.yaml says.

    For ``above_takeoff`` altitudes the DEM of ``terrain`` is sampled under the first pose.
    """
    cfg = campaign.config.poses
    map_frame = campaign_map_frame(campaign)

    def dem_height(lat: float, lon: float) -> float:
        e, n = map_frame.to_map(np.array([lat]), np.array([lon]))
        return float(terrain.sample_height(e, n)[0])

    return trajectory.frame_poses(
        frames, cfg.altitude, geoid_height_m=cfg.geoid_height_m, dem_height=dem_height
    )
