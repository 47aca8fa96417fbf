"""Reading a campaign: its configuration, trajectories, frames and pose logs.

The pose log (``poses.csv``, the EKF output at its own rate) is interpolated to each frame's
timestamp plus ``poses.time_offset_s``: position linearly (latitude, longitude, altitude),
attitude by SLERP. A frame outside the log's time span is skipped with a stated reason. The
vertical datum is resolved here (see docs/conventions.md): :meth:`Trajectory.frame_poses` returns
orthometric heights, given the geoid (a constant N or a geoid grid, :mod:`autoseg.geo.datum`) for
ellipsoidal heights and a function that samples the DEM for heights above take-off.
"""

from __future__ import annotations

import hashlib
import io
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from autoseg.config import (
    DEFAULT_MAX_POSE_GAP_S,
    CampaignConfig,
    CampaignError,
    load_config,
    read_text,
)
from autoseg.geo.datum import DEFAULT_GEOID_GRID, GeoidGrid, GeoidGridError
from autoseg.geo.rotations import UNIT_TOLERANCE, quat_multiply, slerp

FRAME_COLUMNS = ("frame", "timestamp")
POSE_COLUMNS = ("timestamp", "lat", "lon", "alt", "qw", "qx", "qy", "qz")
IMAGE_SUFFIXES = (".png", ".tif", ".tiff")
GIMBAL_COLUMNS = ("timestamp", "qw", "qx", "qy", "qz")
#: What each ``gimbal.frame`` means: the quaternions of ``gimbal.csv`` rotate camera vectors into...
GIMBAL_FRAMES = {"body": "camera (OpenCV) -> body (FRD)", "ned": "camera (OpenCV) -> NED"}


@dataclass(frozen=True)
class PoseLog:
    """An EKF pose log: times (s), WGS84 lat/lon (deg), altitude (m), ``q_ned_body`` (w,x,y,z)."""

    path: Path
    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    q: np.ndarray
    #: the file line of each sample (``None``: one header line, no blank lines)
    lines: np.ndarray | None = None

    def line(self, i: int) -> int:
        """The ``poses.csv`` line of sample ``i``."""
        return int(self.lines[i]) if self.lines is not None else i + 2

    def gap_at(self, time: float) -> tuple[int, float]:
        """The sample interval holding ``time`` (inside the span): ``(i, t[i + 1] - t[i])``.

        A time that equals a sample is no interpolation: its gap is 0.
        """
        i = int(np.clip(np.searchsorted(self.t, time, side="right") - 1, 0, len(self.t) - 2))
        if time == self.t[i] or time == self.t[i + 1]:
            return i, 0.0
        return i, float(self.t[i + 1] - self.t[i])

    @property
    def span(self) -> tuple[float, float]:
        """First and last timestamp."""
        return float(self.t[0]), float(self.t[-1])

    def interpolate(self, times: np.ndarray) -> tuple[np.ndarray, ...]:
        """Pose at ``times`` (inside the span): ``(lat, lon, alt, q)``; linear + SLERP."""
        times = np.asarray(times, dtype=np.float64)
        if times.size and (times.min() < self.t[0] or times.max() > self.t[-1]):
            raise ValueError("times outside the pose log's span; filter with `covers` first")
        i = np.clip(np.searchsorted(self.t, times, side="right") - 1, 0, len(self.t) - 2)
        frac = (times - self.t[i]) / (self.t[i + 1] - self.t[i])

        def lerp(a: np.ndarray) -> np.ndarray:
            return a[i] + frac * (a[i + 1] - a[i])

        return lerp(self.lat), lerp(self.lon), lerp(self.alt), slerp(self.q[i], self.q[i + 1], frac)

    def covers(self, times: np.ndarray) -> np.ndarray:
        """Whether each time lies inside the log's span."""
        times = np.asarray(times, dtype=np.float64)
        return (times >= self.t[0]) & (times <= self.t[-1])


def _check_quaternions_and_times(
    path: Path, lines: list[int], t: np.ndarray, q: np.ndarray, convention: str, what: str
) -> np.ndarray:
    """Check a log's quaternions and times; returns the quaternions' norms.

    Unit quaternions, strictly increasing times and two samples at least, else a
    :class:`CampaignError` at the file line. ``convention`` ends the hint of a non-unit quaternion (after "Hamilton, scalar first, "),
    ``what`` names the samples ("pose", "gimbal").
    """
    norms = np.linalg.norm(q, axis=1)
    off = np.abs(norms - 1.0) > UNIT_TOLERANCE
    if off.any():
        row = int(np.flatnonzero(off)[0])
        raise CampaignError(
            f"{path}:{lines[row]}: quaternion (qw, qx, qy, qz) = {q[row].tolist()} has norm "
            f"{norms[row]:.6f}, not 1; write unit quaternions (Hamilton, scalar first, {convention}"
        )
    steps = np.diff(t)
    if (steps <= 0).any():
        row = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise CampaignError(
            f"{path}:{lines[row]}: timestamp {t[row]} does not increase after {t[row - 1]}; sort "
            "the log by time and drop duplicate samples"
        )
    if len(t) < 2:
        raise CampaignError(f"{path}: needs at least two {what} samples to interpolate")
    return norms


def _read_csv(path: Path, columns: tuple[str, ...], fix: str) -> pd.DataFrame:
    """The CSV's rows; ``df.attrs["lines"]`` holds each row's file line (blank lines skipped)."""
    if not path.exists():
        raise CampaignError(f"{path} is missing; {fix}")
    text = read_text(path)
    kept = [(n, ln) for n, ln in enumerate(text.splitlines(), start=1) if ln.strip()]
    try:
        df = pd.read_csv(io.StringIO("\n".join(ln for _, ln in kept)), skipinitialspace=True)
    except Exception as exc:  # pandas raises several parser errors
        raise CampaignError(f"{path}: cannot be parsed as CSV ({exc}); {fix}") from exc
    if len(df) != len(kept) - 1:  # quoted newlines: fall back to counting rows
        df.attrs["lines"] = np.arange(len(df)) + 2
    else:
        df.attrs["lines"] = np.array([n for n, _ in kept[1:]], dtype=np.int64)
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise CampaignError(
            f"{path}:1: missing column(s) {missing}; the header must name {list(columns)}"
        )
    if df.empty:
        raise CampaignError(f"{path}: has a header but no rows; {fix}")
    return df


def read_pose_log(path: Path) -> PoseLog:
    """Read and validate ``poses.csv``: numbers, finite, increasing times, unit quaternions."""
    fix = "it is the EKF log with columns " + ", ".join(POSE_COLUMNS)
    df = _read_csv(path, POSE_COLUMNS, fix)
    values = df[list(POSE_COLUMNS)].apply(pd.to_numeric, errors="coerce").to_numpy(np.float64)
    lines = df.attrs["lines"]
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raw = path.read_text(encoding="utf-8-sig").splitlines()[lines[row] - 1].strip()
        raise CampaignError(
            f"{path}:{lines[row]}: column `{POSE_COLUMNS[col]}` is not a finite number in "
            f"{raw!r} ({int(bad.any(axis=1).sum())} row(s) affected); remove or repair the "
            "row(s) (the EKF had no solution there)"
        )
    t, lat, lon, alt = values[:, 0], values[:, 1], values[:, 2], values[:, 3]
    q = values[:, 4:8]
    norms = _check_quaternions_and_times(
        path,
        lines,
        t,
        q,
        "body FRD -> NED); a norm far from 1 often means the columns are in the wrong order",
        "pose",
    )
    if (np.abs(lat) > 90).any() or (np.abs(lon) > 180).any():
        row = int(np.flatnonzero((np.abs(lat) > 90) | (np.abs(lon) > 180))[0])
        raise CampaignError(
            f"{path}:{lines[row]}: lat/lon ({lat[row]}, {lon[row]}) out of range; they are WGS84 "
            "degrees (are the columns swapped or in radians?)"
        )
    return PoseLog(path=path, t=t, lat=lat, lon=lon, alt=alt, q=q / norms[:, None], lines=lines)


@dataclass(frozen=True)
class GimbalLog:
    """A per-frame camera attitude log (``gimbal.csv``): times (s) and unit quaternions (w,x,y,z).

    ``frame`` says what the quaternions rotate camera (OpenCV) vectors into: ``body`` (FRD, the
    convention of ``camera.mount.quaternion_wxyz``) or ``ned`` (see :data:`GIMBAL_FRAMES`).
    """

    path: Path
    t: np.ndarray
    q: np.ndarray
    frame: str = "body"
    lines: np.ndarray | None = None

    def line(self, i: int) -> int:
        """The ``gimbal.csv`` line of sample ``i``."""
        return int(self.lines[i]) if self.lines is not None else i + 2

    def gap_at(self, time: float) -> tuple[int, float]:
        """The sample interval holding ``time``: ``(i, t[i + 1] - t[i])``, 0 on a sample."""
        i = int(np.clip(np.searchsorted(self.t, time, side="right") - 1, 0, len(self.t) - 2))
        if time == self.t[i] or time == self.t[i + 1]:
            return i, 0.0
        return i, float(self.t[i + 1] - self.t[i])

    def covers(self, time: float) -> bool:
        """Whether ``time`` lies inside the log's span."""
        return bool(self.t[0] <= time <= self.t[-1])

    def interpolate(self, times: np.ndarray) -> np.ndarray:
        """SLERP of the attitude at ``times`` (inside the span), ``(N, 4)``; as :class:`PoseLog`."""
        times = np.asarray(times, dtype=np.float64)
        if times.size and (times.min() < self.t[0] or times.max() > self.t[-1]):
            raise ValueError("times outside the gimbal log's span; such frames are skipped")
        i = np.clip(np.searchsorted(self.t, times, side="right") - 1, 0, len(self.t) - 2)
        frac = (times - self.t[i]) / (self.t[i + 1] - self.t[i])
        return slerp(self.q[i], self.q[i + 1], frac)


def read_gimbal_log(path: Path, frame: str = "body") -> GimbalLog:
    """Read and validate ``gimbal.csv`` as :func:`read_pose_log` does ``poses.csv``.

    Every sample must be finite, times strictly increasing, quaternions of unit norm (within
    :data:`~autoseg.geo.rotations.UNIT_TOLERANCE`; normalised on reading); errors name the line.
    """
    if frame not in GIMBAL_FRAMES:
        raise ValueError(f"gimbal frame {frame!r} is not one of {sorted(GIMBAL_FRAMES)}")
    meaning = GIMBAL_FRAMES[frame]
    fix = f"it is the gimbal log with columns {', '.join(GIMBAL_COLUMNS)} ({meaning})"
    df = _read_csv(path, GIMBAL_COLUMNS, fix)
    values = df[list(GIMBAL_COLUMNS)].apply(pd.to_numeric, errors="coerce").to_numpy(np.float64)
    lines = df.attrs["lines"]
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise CampaignError(
            f"{path}:{lines[row]}: column `{GIMBAL_COLUMNS[col]}` is not a finite number "
            f"({int(bad.any(axis=1).sum())} row(s) affected); remove or repair the row(s)"
        )
    t, q = values[:, 0], values[:, 1:5]
    norms = _check_quaternions_and_times(
        path, lines, t, q, f"{meaning} as campaign.yaml's gimbal.frame says)", "gimbal"
    )
    return GimbalLog(path=path, t=t, q=q / norms[:, None], frame=frame, lines=lines)


@dataclass(frozen=True)
class Frame:
    """One thermal frame of a trajectory."""

    index: int
    line: int
    path: Path
    stem: str
    timestamp: float
    label_path: Path | None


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


def read_trajectory(
    root: Path,
    time_offset_s: float = 0.0,
    *,
    max_gap_s: float = DEFAULT_MAX_POSE_GAP_S,
    campaign: Path | None = None,
    gimbal_frame: str = "body",
) -> Trajectory:
    """Read ``frames.csv`` and ``poses.csv`` of one trajectory folder, validating both.

    Frames whose time the pose log does not cover, whose time falls between two pose samples more
    than ``max_gap_s`` apart (no interpolation across a hole in the log), or whose file is
    missing, are kept in :attr:`Trajectory.skipped` with a reason instead of failing the
    trajectory. With ``campaign`` (the campaign folder, resolved) every file read must stay inside
    it after resolving symlinks. An optional ``gimbal.csv`` (read as ``gimbal_frame``, campaign.yaml
    ``gimbal.frame``) is validated the same way; frames outside its span or in one of its gaps
    are skipped too.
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
        rel = Path(name.strip())
        if not np.isfinite(ts):
            raise CampaignError(
                f"{frames_csv}:{line}: timestamp {df['timestamp'].iloc[i]!r} is not a number; "
                "write seconds on the pose log's clock"
            )
        if rel.is_absolute() or ".." in rel.parts:
            raise CampaignError(
                f"{frames_csv}:{line}: frame path {name!r} must be relative to {root} and stay inside it"
            )
        if rel.suffix.lower() not in IMAGE_SUFFIXES:
            raise CampaignError(
                f"{frames_csv}:{line}: frame {name!r} is not a PNG or TIFF ({IMAGE_SUFFIXES})"
            )
        stem = rel.stem
        if stem in seen:
            raise CampaignError(
                f"{frames_csv}:{line}: frame stem {stem!r} repeats line {seen[stem]}; outputs are "
                "named by stem, so stems must be unique within a trajectory"
            )
        seen[stem] = line
        label = root / "labels" / f"{stem}.png"
        where = f"{frames_csv}:{line}"
        _inside(root / rel, boundary, "frame", where)
        if label.exists():
            _inside(label, boundary, "ground truth", where)
        frame = Frame(i, line, root / rel, stem, float(ts), label if label.exists() else None)
        t = ts + time_offset_s
        covered = poses.t[0] <= t <= poses.t[-1]
        k, gap = poses.gap_at(t) if covered else (0, 0.0)
        if not covered:
            skipped.append(
                SkippedFrame(
                    frame,
                    f"{frames_csv}:{line}: frame time {ts:.3f} s (+ offset {time_offset_s} s) lies "
                    f"outside the pose log {poses.path.name} span [{poses.t[0]:.3f}, "
                    f"{poses.t[-1]:.3f}] s; check poses.time_offset_s or the clocks",
                )
            )
        elif gap > max_gap_s:
            skipped.append(
                SkippedFrame(
                    frame,
                    f"{frames_csv}:{line}: frame time {ts:.3f} s falls in a {gap:.3f} s gap of "
                    f"the pose log ({poses.path.name} lines {poses.line(k)}-{poses.line(k + 1)}, "
                    f"t = {poses.t[k]:.3f} to {poses.t[k + 1]:.3f} s), longer than "
                    f"poses.max_gap_s = {max_gap_s} s; the pose is not interpolated across it "
                    "(repair the log or raise poses.max_gap_s)",
                )
            )
        elif gimbal is not None and not gimbal.covers(t):
            skipped.append(
                SkippedFrame(
                    frame,
                    f"{frames_csv}:{line}: frame time {ts:.3f} s (+ offset {time_offset_s} s) lies "
                    f"outside the gimbal log {gimbal.path.name} span [{gimbal.t[0]:.3f}, "
                    f"{gimbal.t[-1]:.3f}] s; gimbal.csv is on the pose log's clock",
                )
            )
        elif gimbal is not None and gimbal.gap_at(t)[1] > max_gap_s:
            k, gap = gimbal.gap_at(t)
            skipped.append(
                SkippedFrame(
                    frame,
                    f"{frames_csv}:{line}: frame time {ts:.3f} s falls in a {gap:.3f} s gap of "
                    f"the gimbal log ({gimbal.path.name} lines {gimbal.line(k)}-"
                    f"{gimbal.line(k + 1)}), longer than poses.max_gap_s = {max_gap_s} s; the "
                    "attitude is not interpolated across it",
                )
            )
        elif not frame.path.exists():
            skipped.append(
                SkippedFrame(frame, f"{frames_csv}:{line}: frame file {frame.path} is missing")
            )
        else:
            frames.append(frame)
    return Trajectory(root.name, root, frames, poses, time_offset_s, skipped, gimbal=gimbal)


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
    trajs = [
        read_trajectory(
            traj_root / i,
            config.poses.time_offset_s,
            max_gap_s=config.poses.max_gap_s,
            campaign=root,
            gimbal_frame=config.gimbal.frame,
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
