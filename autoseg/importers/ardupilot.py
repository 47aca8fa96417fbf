"""ArduPilot DataFlash ``.bin`` -> campaign, read with pymavlink (docs/importers.md#ardupilot).

* Position: ``POS`` (the EKF's ``Lat``, ``Lng`` degrees, ``Alt`` metres above mean sea level:
  ``poses.altitude: orthometric``), else ``GPS`` (``Status >= 3``; ``Alt`` the receiver's MSL
  height, also orthometric).
* Attitude: ``ATT`` ``Roll``, ``Pitch``, ``Yaw`` (degrees; aerospace z-y'-x'' Euler angles of the
  body FRD frame in NED, yaw clockwise from true north): ``q_ned_body = Rz(yaw) Ry(pitch)
  Rx(roll)``.
* Time: ``TimeUS`` (microseconds since boot) / 1e6 for poses and frames.
* Frames: ``CAM`` (else ``TRIG``) times, the n-th to the n-th frame of the folder in name order; or
  a frame-times CSV plus a clock offset, as for PX4.

The pose log is the union of position and attitude times, as for PX4 (``px4.merge``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from autoseg.geo.rotations import quat_from_euler_zyx
from autoseg.importers._campaign import (
    ImportedCampaign,
    ImportedTrajectory,
    ImportInputError,
    default_sources,
)
from autoseg.importers.frames import frame_files, frames_in_span, read_frame_times
from autoseg.importers.px4 import Track, merge

TYPES = ("POS", "GPS", "ATT", "CAM", "TRIG")


def read_messages(path: Path) -> dict[str, list[dict[str, Any]]]:
    """The ``POS``, ``GPS``, ``ATT``, ``CAM``, ``TRIG`` messages of a DataFlash log."""
    from pymavlink import DFReader

    if not path.is_file():
        raise ImportInputError(f"{path}: no such DataFlash log")
    try:
        log = DFReader.DFReader_binary(str(path))
    except Exception as exc:  # pymavlink raises assorted errors on a foreign file
        raise ImportInputError(f"{path}: not a readable DataFlash .bin log ({exc})") from exc
    out: dict[str, list[dict[str, Any]]] = {t: [] for t in TYPES}
    while (m := log.recv_match(type=list(TYPES))) is not None:
        out[m.get_type()].append(m.to_dict())
    return out


def _col(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    return np.array([r[key] for r in rows], dtype=np.float64)


def position(msgs: dict[str, list[dict[str, Any]]], path: Path, source: str = "auto") -> Track:
    """Position track from ``POS`` (``auto``/``pos``) or ``GPS`` (``gps``, 3D fixes)."""
    if source in ("auto", "pos") and msgs["POS"]:
        rows = msgs["POS"]
        return Track(
            _col(rows, "TimeUS") / 1e6,
            _col(rows, "Lat"),
            _col(rows, "Lng"),
            _col(rows, "Alt"),
            "orthometric",
            "POS",
        )
    if source == "pos":
        raise ImportInputError(f"{path}: no POS messages; use GPS (--position gps)")
    rows = [r for r in msgs["GPS"] if r.get("Status", 0) >= 3]
    if not rows:
        raise ImportInputError(
            f"{path}: no position (POS messages or GPS with a 3D fix, Status >= 3)"
        )
    return Track(
        _col(rows, "TimeUS") / 1e6,
        _col(rows, "Lat"),
        _col(rows, "Lng"),
        _col(rows, "Alt"),
        "orthometric",
        "GPS",
    )


def attitude(msgs: dict[str, list[dict[str, Any]]], path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``ATT`` times (s) and ``q_ned_body`` from its Euler angles (degrees)."""
    rows = msgs["ATT"]
    if not rows:
        raise ImportInputError(f"{path}: no ATT messages; the attitude is needed")
    angles = np.deg2rad(np.stack([_col(rows, k) for k in ("Yaw", "Pitch", "Roll")], axis=1))
    q = np.array([quat_from_euler_zyx(*a) for a in angles])
    return _col(rows, "TimeUS") / 1e6, q


def import_ardupilot(
    log: str | Path,
    frames_dir: str | Path,
    camera: dict[str, Any],
    *,
    frame_times: str | Path | None = None,
    clock_offset_s: float = 0.0,
    position_source: str = "auto",
    name: str | None = None,
    sources: dict[str, Any] | None = None,
) -> ImportedCampaign:
    """Read an ArduPilot ``.bin`` log and a folder of frames into an :class:`ImportedCampaign`.

    Arguments as :func:`autoseg.importers.px4.import_px4`; ``position_source`` is ``auto``,
    ``pos`` or ``gps``.
    """
    log = Path(log)
    msgs = read_messages(log)
    track = position(msgs, log, position_source)
    t_att, q_att = attitude(msgs, log)
    t, lat, lon, alt, q = merge(track, t_att, q_att)
    files = frame_files(Path(frames_dir), camera)
    if frame_times is not None:
        times = read_frame_times(Path(frame_times), files)
        frame_t = np.array([times[f.name] for f in files]) + clock_offset_s
        timing = f"{frame_times} + {clock_offset_s} s"
    else:
        kind = "CAM" if msgs["CAM"] else "TRIG" if msgs["TRIG"] else None
        if kind is None:
            raise ImportInputError(
                f"{log}: no CAM or TRIG messages; give the frames' times (--frame-times CSV "
                "with frame,timestamp and --clock-offset)"
            )
        trig = np.sort(_col(msgs[kind], "TimeUS") / 1e6)
        if len(trig) != len(files):
            raise ImportInputError(
                f"{log}: {len(trig)} {kind} messages but {frames_dir} holds {len(files)} frames;"
                " remove the extra frames or give --frame-times"
            )
        frame_t, timing = trig, kind
    frames = frames_in_span(files, frame_t, t, log)
    traj = ImportedTrajectory(
        id=log.stem,
        t=t,
        lat=lat,
        lon=lon,
        alt=alt,
        q_wxyz=q,
        frames=frames,
    )
    provenance = {
        "importer": "ardupilot",
        "log": str(log),
        "position": track.topic,
        "altitude_datum": track.datum,
        "attitude": "ATT Roll/Pitch/Yaw (degrees)",
        "frame_times": timing,
        "poses": int(len(t)),
        "frames": len(files),
        "not_recovered": [
            "camera intrinsics and mount (from the camera file given)",
            "gimbal attitude (MNT messages are not read; fixed mount assumed)",
        ],
    }
    return ImportedCampaign(
        name=name or log.stem,
        camera=camera,
        poses={"attitude": "body_to_ned", "altitude": track.datum},
        sources=sources or default_sources(),
        trajectories=[traj],
        provenance=provenance,
    )
