"""One trajectory folder: its frames (``frames.csv``), the frames skipped and why, poses at frame times."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from autoseg.campaign.logs import GimbalLog, PoseLog, _read_csv, read_gimbal_log, read_pose_log
from autoseg.config import (
    DEFAULT_MAX_POSE_GAP_S,
    CampaignError,
)
from autoseg.geo.datum import GeoidGrid, GeoidGridError
from autoseg.geo.rotations import quat_multiply

if TYPE_CHECKING:
    from autoseg.storage.campaigns import RemoteCampaign

FRAME_COLUMNS = ("frame", "timestamp")


IMAGE_SUFFIXES = (".png", ".tif", ".tiff")


@dataclass(frozen=True)
class Frame:
    """One thermal frame of a trajectory."""

    index: int
    line: int
    path: Path
    stem: str
    timestamp: float
    label_path: Path | None
    #: the frame's object URL when the campaign lives in a store (read when labelled)
    url: str | None = None
    #: the ground truth's object URL, likewise (``label_path`` is then where it would be staged)
    label_url: str | None = None

    @property
    def source(self) -> str | Path:
        """What to read the frame from: its object URL, else its file."""
        return self.url or self.path

    @property
    def label_source(self) -> str | Path | None:
        """What to read the ground truth from: its object URL, else its file (``None``: none)."""
        return self.label_url or self.label_path


@dataclass(frozen=True)
class FramePose:
    """A frame's interpolated pose with orthometric height (see docs/conventions.md)."""

    lat: float
    lon: float
    height: float
    q_ned_body: np.ndarray
    #: camera (OpenCV) -> body (FRD) from ``gimbal.csv`` (``None``: the fixed mount rotation)
    q_body_cam: np.ndarray | None = None


@dataclass(frozen=True)
class SkippedFrame:
    """A frame that will not be processed, with the reason and the fix."""

    frame: Frame
    reason: str


@dataclass
class Trajectory:
    """One flight: its frames and its pose log."""

    id: str
    root: Path
    frames: list[Frame]
    poses: PoseLog
    time_offset_s: float = 0.0
    skipped: list[SkippedFrame] = field(default_factory=list)
    #: the geoid grid for ellipsoidal heights (set by :func:`load_campaign`; ``None``: EGM96)
    geoid: GeoidGrid | None = None
    #: the per-frame camera attitude (``gimbal.csv``), replacing the fixed mount rotation
    gimbal: GimbalLog | None = None

    def frame_poses(
        self,
        frames: list[Frame],
        altitude: str,
        *,
        geoid_height_m: float | None = None,
        dem_height: Callable[[float, float], float] | None = None,
    ) -> list[FramePose]:
        """Interpolated poses of ``frames`` (all covered by the log), heights orthometric.

        For ``ellipsoid`` heights ``H = h - N``: ``N`` is ``geoid_height_m`` when given, else
        computed per pose from :attr:`geoid` (default EGM96). ``dem_height(lat, lon)`` (needed for
        ``above_takeoff``) samples the DEM; the take-off elevation is the DEM under the log's
        first pose. With a :attr:`gimbal` log each pose also carries ``q_body_cam``, the gimbal
        attitude SLERP-interpolated to the frame time (``ned`` logs turned into camera -> body by
        the interpolated body attitude: ``q_body_cam = conj(q_ned_body) * q_ned_cam``).
        """
        times = np.array([f.timestamp for f in frames]) + self.time_offset_s
        lat, lon, alt, q = self.poses.interpolate(times)
        cams: list[np.ndarray | None] = [None] * len(frames)
        if self.gimbal is not None and len(frames):
            g = self.gimbal.interpolate(times)
            if self.gimbal.frame == "ned":
                g = quat_multiply(q * np.array([1.0, -1.0, -1.0, -1.0]), g)
                g /= np.linalg.norm(g, axis=1, keepdims=True)
            cams = list(g)
        if altitude == "orthometric":
            height = alt
        elif altitude == "ellipsoid":
            if geoid_height_m is not None:
                height = alt - geoid_height_m
            else:
                try:
                    height = (self.geoid or GeoidGrid.find()).orthometric(alt, lat, lon)
                except GeoidGridError as e:
                    raise CampaignError(f"{self.poses.path}: {e}") from None
        elif altitude == "above_takeoff":
            if dem_height is None:
                raise ValueError("above_takeoff altitude needs the DEM")
            ground = dem_height(float(self.poses.lat[0]), float(self.poses.lon[0]))
            if not np.isfinite(ground):
                raise CampaignError(
                    f"{self.poses.path}:{self.poses.line(0)}: the DEM has no elevation under the first pose "
                    f"({self.poses.lat[0]:.6f}, {self.poses.lon[0]:.6f}), needed for altitude "
                    "'above_takeoff'; extend the elevation raster or use orthometric altitudes"
                )
            height = alt + ground
        else:
            raise ValueError(f"unknown altitude mode {altitude!r}")
        return [
            FramePose(float(a), float(b), float(h), qq, gc)
            for a, b, h, qq, gc in zip(lat, lon, height, q, cams, strict=True)
        ]


def _inside(path: Path, boundary: Path | None, what: str, where: str) -> None:
    """Refuse ``path`` when, symlinks resolved, it leaves the campaign folder ``boundary``."""
    if boundary is None:
        return
    real = path.resolve()
    if not real.is_relative_to(boundary):
        raise CampaignError(
            f"{where}: {what} {path} resolves to {real}, outside the campaign {boundary} (a "
            "symlink?); copy the file into the campaign instead of linking to it"
        )


def _frame_path(where: str, root: Path, name: str, ts: float, raw_ts: object) -> Path:
    """A ``frames.csv`` row's frame path, relative to ``root``, once its row is checked."""
    rel = Path(name.strip())
    if not np.isfinite(ts):
        raise CampaignError(
            f"{where}: timestamp {raw_ts!r} is not a number; write seconds on the pose log's clock"
        )
    if rel.is_absolute() or ".." in rel.parts:
        raise CampaignError(
            f"{where}: frame path {name!r} must be relative to {root} and stay inside it"
        )
    if rel.suffix.lower() not in IMAGE_SUFFIXES:
        raise CampaignError(f"{where}: frame {name!r} is not a PNG or TIFF ({IMAGE_SUFFIXES})")
    return rel


def _skip_reason(
    frame: Frame,
    where: str,
    time_offset_s: float,
    poses: PoseLog,
    gimbal: GimbalLog | None,
    max_gap_s: float,
) -> str | None:
    """Why a frame cannot be labelled (outside or in a gap of a log, file missing), or ``None``."""
    ts = frame.timestamp
    t = ts + time_offset_s
    covered = poses.t[0] <= t <= poses.t[-1]
    k, gap = poses.gap_at(t) if covered else (0, 0.0)
    if not covered:
        return (
            f"{where}: frame time {ts:.3f} s (+ offset {time_offset_s} s) lies "
            f"outside the pose log {poses.path.name} span [{poses.t[0]:.3f}, "
            f"{poses.t[-1]:.3f}] s; check poses.time_offset_s or the clocks"
        )
    if gap > max_gap_s:
        return (
            f"{where}: frame time {ts:.3f} s falls in a {gap:.3f} s gap of "
            f"the pose log ({poses.path.name} lines {poses.line(k)}-{poses.line(k + 1)}, "
            f"t = {poses.t[k]:.3f} to {poses.t[k + 1]:.3f} s), longer than "
            f"poses.max_gap_s = {max_gap_s} s; the pose is not interpolated across it "
            "(repair the log or raise poses.max_gap_s)"
        )
    if gimbal is not None and not gimbal.covers(t):
        return (
            f"{where}: frame time {ts:.3f} s (+ offset {time_offset_s} s) lies "
            f"outside the gimbal log {gimbal.path.name} span [{gimbal.t[0]:.3f}, "
            f"{gimbal.t[-1]:.3f}] s; gimbal.csv is on the pose log's clock"
        )
    if gimbal is not None and gimbal.gap_at(t)[1] > max_gap_s:
        k, gap = gimbal.gap_at(t)
        return (
            f"{where}: frame time {ts:.3f} s falls in a {gap:.3f} s gap of "
            f"the gimbal log ({gimbal.path.name} lines {gimbal.line(k)}-"
            f"{gimbal.line(k + 1)}), longer than poses.max_gap_s = {max_gap_s} s; the "
            "attitude is not interpolated across it"
        )
    if frame.url is None and not frame.path.exists():
        return f"{where}: frame file {frame.path} is missing"
    return None


def _object_urls(
    remote: RemoteCampaign | None, trajectory: str, frame: Path, label: str
) -> tuple[str | None, str | None]:
    """The object URLs of a frame and its ground truth in a remote campaign (absent: ``None``)."""
    if remote is None:
        return None, None
    base = f"trajectories/{trajectory}"
    names = (f"{base}/{frame.as_posix()}", f"{base}/labels/{label}")
    return tuple(remote.url_of(n) if remote.has(n) else None for n in names)  # type: ignore[return-value]


def read_trajectory(
    root: Path,
    time_offset_s: float = 0.0,
    *,
    max_gap_s: float = DEFAULT_MAX_POSE_GAP_S,
    campaign: Path | None = None,
    gimbal_frame: str = "body",
    remote: RemoteCampaign | None = None,
) -> Trajectory:
    """Read ``frames.csv`` and ``poses.csv`` of one trajectory folder, validating both.

    Frames whose time the pose log does not cover, whose time falls between two pose samples more
    than ``max_gap_s`` apart (no interpolation across a hole in the log), or whose file is
    missing, are kept in :attr:`Trajectory.skipped` with a reason instead of failing the
    trajectory. With ``campaign`` (the campaign folder, resolved) every file read must stay inside
    it after resolving symlinks. An optional ``gimbal.csv`` (read as ``gimbal_frame``, campaign.yaml
    ``gimbal.frame``) is validated the same way; frames outside its span or in one of its gaps
    are skipped too. With ``remote`` (a campaign staged from a store) frames and labels are
    the store's objects, named by URL (:attr:`Frame.url`), looked up in its listing.
    """
    boundary = campaign.resolve() if campaign is not None else None
    for name in ("poses.csv", "frames.csv"):
        _inside(root / name, boundary, name, str(root))
    poses = read_pose_log(root / "poses.csv")
    gimbal = None
    if (root / "gimbal.csv").exists():
        _inside(root / "gimbal.csv", boundary, "gimbal.csv", str(root))
        gimbal = read_gimbal_log(root / "gimbal.csv", gimbal_frame)
    frames_csv = root / "frames.csv"
    df = _read_csv(frames_csv, FRAME_COLUMNS, "it lists the thermal frames: frame, timestamp")
    stamps = pd.to_numeric(df["timestamp"], errors="coerce").to_numpy(np.float64)
    frames: list[Frame] = []
    skipped: list[SkippedFrame] = []
    seen: dict[str, int] = {}
    for i, (name, ts) in enumerate(zip(df["frame"].astype(str), stamps, strict=True)):
        line = int(df.attrs["lines"][i])
        where = f"{frames_csv}:{line}"
        rel = _frame_path(where, root, name, ts, df["timestamp"].iloc[i])
        stem = rel.stem
        if stem in seen:
            raise CampaignError(
                f"{frames_csv}:{line}: frame stem {stem!r} repeats line {seen[stem]}; outputs are "
                "named by stem, so stems must be unique within a trajectory"
            )
        seen[stem] = line
        label = root / "labels" / f"{stem}.png"
        _inside(root / rel, boundary, "frame", where)
        if label.exists():
            _inside(label, boundary, "ground truth", where)
        urls = _object_urls(remote, root.name, rel, label.name)
        has_label = label.exists() or urls[1] is not None
        frame = Frame(i, line, root / rel, stem, float(ts), label if has_label else None, *urls)
        reason = _skip_reason(frame, where, time_offset_s, poses, gimbal, max_gap_s)
        if reason is None:
            frames.append(frame)
        else:
            skipped.append(SkippedFrame(frame, reason))
    return Trajectory(root.name, root, frames, poses, time_offset_s, skipped, gimbal=gimbal)
