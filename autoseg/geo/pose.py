"""Camera poses in the map and render frames (see docs/conventions.md).

``camera_pose`` turns a vehicle position (WGS84 + orthometric height), its attitude ``q_ned_body``
and the camera mount into a :class:`CameraPose`: the camera centre in the map frame (UTM E, N,
orthometric H) and ``R_render_cam``. ``map_to_render`` expresses map points in the per-frame render
frame (x grid east, y grid north, z up, origin at the camera, horizontal offsets divided by the
point scale factor ``k``, Earth curvature drop ``(1 - kappa) d^2 / 2R`` applied).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autoseg.geo.camera import CameraMount
from autoseg.geo.rotations import UNIT_TOLERANCE, quat_to_matrix
from autoseg.geo.utm import MapFrame, r_render_ned_from_convergence

#: Mean Earth radius used for the curvature drop and the horizon dip, metres.
EARTH_RADIUS_M = 6_371_000.0


@dataclass
class CameraPose:
    """One camera pose.

    Attributes:
        position_map: ``(3,)`` camera centre ``(E, N, H)``: UTM metres, orthometric height metres.
        R_render_cam: ``(3, 3)`` rotation, camera (OpenCV) vectors -> render-frame vectors.
        scale_factor: UTM point scale factor ``k`` at the camera.
        convergence_rad: grid convergence ``gamma`` at the camera (clockwise, grid -> true north).
        crs: the map frame's CRS.
    """

    position_map: np.ndarray
    R_render_cam: np.ndarray  # noqa: N815
    scale_factor: float
    convergence_rad: float
    crs: str = ""

    def __post_init__(self) -> None:
        self.position_map = np.asarray(self.position_map, dtype=np.float64).reshape(3)
        self.R_render_cam = np.asarray(self.R_render_cam, dtype=np.float64).reshape(3, 3)
        if not np.all(np.isfinite(self.position_map)):
            raise ValueError(f"camera position {self.position_map} is not finite")
        if not np.allclose(self.R_render_cam @ self.R_render_cam.T, np.eye(3), atol=1e-6):
            raise ValueError("R_render_cam is not a rotation matrix")
        self.scale_factor = float(self.scale_factor)
        self.convergence_rad = float(self.convergence_rad)

    @property
    def easting(self) -> float:
        """Camera UTM easting, metres."""
        return float(self.position_map[0])

    @property
    def northing(self) -> float:
        """Camera UTM northing, metres."""
        return float(self.position_map[1])

    @property
    def height(self) -> float:
        """Camera orthometric height, metres."""
        return float(self.position_map[2])

    @property
    def optical_axis_render(self) -> np.ndarray:
        """The optical axis (camera +z) in the render frame, ``(3,)`` unit vector."""
        return self.R_render_cam[:, 2].copy()


def _check_quaternions(q: np.ndarray) -> np.ndarray:
    if q.shape[-1] != 4:
        raise ValueError(f"q_ned_body must have 4 components (w, x, y, z), got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("q_ned_body contains NaN or infinite values")
    norm = np.linalg.norm(q, axis=-1)
    bad = np.abs(norm - 1.0) > UNIT_TOLERANCE
    if np.any(bad):
        i = int(np.flatnonzero(np.atleast_1d(bad))[0])
        raise ValueError(
            f"q_ned_body #{i} has norm {np.atleast_1d(norm)[i]:.6f}; attitudes must be unit "
            "quaternions (Hamilton, scalar first, body-to-NED)"
        )
    return q / norm[..., None]


def camera_poses(
    lat: np.ndarray,
    lon: np.ndarray,
    height_orthometric: np.ndarray,
    q_ned_body: np.ndarray,
    mount: CameraMount,
    frame: MapFrame,
    q_body_cam: np.ndarray | None = None,
) -> list[CameraPose]:
    """Vectorised :func:`camera_pose` for ``N`` vehicle samples.

    Args:
        lat: ``(N,)`` WGS84 latitude of the vehicle (body origin), degrees.
        lon: ``(N,)`` WGS84 longitude, degrees.
        height_orthometric: ``(N,)`` orthometric height of the body origin, metres (the
            campaign reader converts ellipsoidal / above-takeoff altitudes first).
        q_ned_body: ``(N, 4)`` unit quaternions ``(w, x, y, z)``, body (FRD) -> NED.
        mount: the camera mount (``q_body_cam``, translation in body coordinates).
        frame: the campaign's map frame.
        q_body_cam: ``(N, 4)`` per-sample camera (OpenCV) -> body (FRD) rotations of a gimbal
            (``gimbal.csv``), replacing ``mount``'s fixed rotation; the mount translation stays.

    Returns:
        one :class:`CameraPose` per sample.
    """
    lat = np.atleast_1d(np.asarray(lat, dtype=np.float64))
    lon = np.atleast_1d(np.asarray(lon, dtype=np.float64))
    h = np.atleast_1d(np.asarray(height_orthometric, dtype=np.float64))
    q = np.asarray(q_ned_body, dtype=np.float64).reshape(-1, 4)
    n = lat.shape[0]
    if not (lon.shape == lat.shape == h.shape == (n,)) or q.shape[0] != n:
        raise ValueError(
            f"lat {lat.shape}, lon {lon.shape}, height {h.shape} and q_ned_body {q.shape} must "
            "describe the same number of samples"
        )
    for name, arr in (("lat", lat), ("lon", lon), ("height_orthometric", h)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or infinite values")
    q = _check_quaternions(q)
    e, north = frame.to_map(lat, lon)
    gamma = frame.convergence_rad(lat, lon)
    k = frame.scale_factor(lat, lon)
    r_render_ned = r_render_ned_from_convergence(gamma)  # (N, 3, 3)
    r_render_body = r_render_ned @ quat_to_matrix(q)
    if q_body_cam is None:
        r_render_cam = r_render_body @ mount.R_body_cam
    else:
        g = np.asarray(q_body_cam, dtype=np.float64).reshape(-1, 4)
        if g.shape[0] != n:
            raise ValueError(f"q_body_cam {g.shape} must give one rotation per sample ({n})")
        r_render_cam = r_render_body @ quat_to_matrix(_check_quaternions(g))
    offset = r_render_body @ mount.translation  # ground metres in the render frame
    pos = np.stack([e + k * offset[:, 0], north + k * offset[:, 1], h + offset[:, 2]], axis=1)
    return [
        CameraPose(pos[i], r_render_cam[i], float(k[i]), float(gamma[i]), frame.crs)
        for i in range(n)
    ]


def camera_pose(
    lat: float,
    lon: float,
    height_orthometric: float,
    q_ned_body: np.ndarray,
    mount: CameraMount,
    frame: MapFrame,
    q_body_cam: np.ndarray | None = None,
) -> CameraPose:
    """The camera pose of one vehicle sample (see :func:`camera_poses` for the arguments).

    ``R_render_cam = R_render_ned(gamma) @ R(q_ned_body) @ R(q_body_cam)``; camera centre =
    vehicle position + ``R_render_body @ translation_m`` (horizontal part scaled by ``k`` to grid
    metres).
    """
    return camera_poses(
        np.array([lat]),
        np.array([lon]),
        np.array([height_orthometric]),
        np.asarray(q_ned_body, dtype=np.float64).reshape(1, 4),
        mount,
        frame,
        None if q_body_cam is None else np.asarray(q_body_cam, dtype=np.float64).reshape(1, 4),
    )[0]


def map_to_render(
    e: np.ndarray,
    n: np.ndarray,
    h: np.ndarray,
    pose: CameraPose,
    curvature: bool = True,
    refraction: float = 0.0,
) -> np.ndarray:
    """Map points ``(E, N, H)`` to the pose's render frame, ``(...,) -> (..., 3)`` float64.

    ``x = (E - E0) / k``, ``y = (N - N0) / k``, ``z = H - H0 - (1 - refraction) (x^2 + y^2) / 2R``
    (the drop only with ``curvature``; ``R`` = :data:`EARTH_RADIUS_M`).
    """
    e = np.asarray(e, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    h = np.asarray(h, dtype=np.float64)
    out = np.empty(np.broadcast_shapes(e.shape, n.shape, h.shape) + (3,))
    inv_k = 1.0 / pose.scale_factor
    out[..., 0] = (e - pose.position_map[0]) * inv_k
    out[..., 1] = (n - pose.position_map[1]) * inv_k
    out[..., 2] = h - pose.position_map[2]
    if curvature:
        out[..., 2] -= (
            (1.0 - refraction) * (out[..., 0] ** 2 + out[..., 1] ** 2) / (2.0 * EARTH_RADIUS_M)
        )
    return out


def render_to_map_xy(
    x: np.ndarray, y: np.ndarray, pose: CameraPose
) -> tuple[np.ndarray, np.ndarray]:
    """Render-frame horizontal coordinates to map ``(E, N)``: ``E = E0 + k x``, ``N = N0 + k y``."""
    k = pose.scale_factor
    return (
        pose.position_map[0] + k * np.asarray(x, dtype=np.float64),
        pose.position_map[1] + k * np.asarray(y, dtype=np.float64),
    )


def render_to_map(
    points: np.ndarray, pose: CameraPose, curvature: bool = True, refraction: float = 0.0
) -> np.ndarray:
    """Inverse of :func:`map_to_render`: render-frame points ``(..., 3)`` to map ``(E, N, H)``."""
    p = np.asarray(points, dtype=np.float64)
    out = np.empty_like(p)
    e, n = render_to_map_xy(p[..., 0], p[..., 1], pose)
    out[..., 0] = e
    out[..., 1] = n
    out[..., 2] = p[..., 2] + pose.position_map[2]
    if curvature:
        out[..., 2] += (
            (1.0 - refraction) * (p[..., 0] ** 2 + p[..., 1] ** 2) / (2.0 * EARTH_RADIUS_M)
        )
    return out
