"""Back-projection of a frame's pixels onto the map, and each pixel's evidence weight.

:func:`ground_points` (the renderer's geometry), :func:`pixel_footprint`, :func:`relief_factor`
and :func:`pixel_weights`; the formulas are in :mod:`autoseg.landcover_update`'s docstring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autoseg.geo.camera import CameraModel
from autoseg.geo.pose import CameraPose

#: Smallest cosine of the incidence angle in the footprint (86 deg: grazing rays).
MIN_COS_INCIDENCE = 0.05
#: Typical height of what stands on the ground (canopy, roofs), metres: :func:`relief_factor`.
RELIEF_M = 6.0


@dataclass(frozen=True)
class GroundPoints:
    """Back-projected pixels of one frame.

    Attributes:
        easting: float64 ``(H, W)`` UTM easting of each pixel's ground point (NaN: no terrain).
        northing: float64 ``(H, W)`` UTM northing (NaN: no terrain).
        height: float64 ``(H, W)`` orthometric height (Earth-curvature drop undone), NaN: none.
        hit: bool ``(H, W)``, the pixel met terrain (``depth > 0``).
    """

    easting: np.ndarray
    northing: np.ndarray
    height: np.ndarray
    hit: np.ndarray


def _render_rays(camera: CameraModel, pose: CameraPose) -> np.ndarray:
    """``R_render_cam @ (x, y, 1)`` of every raw pixel (undistorted), ``(H, W, 3)`` float64."""
    xy = camera.normalized_pixel_grid()
    r = pose.R_render_cam
    return xy[..., 0, None] * r[:, 0] + xy[..., 1, None] * r[:, 1] + r[:, 2]


def ground_points(
    depth: np.ndarray,
    camera: CameraModel,
    pose: CameraPose,
    *,
    surface_height: np.ndarray | None = None,
    earth_radius_m: float = 6_371_000.0,
    rays: np.ndarray | None = None,
) -> GroundPoints:
    """Back-project every pixel through its depth onto the map frame (the renderer's geometry).

    Args:
        depth: ``(H, W)`` metres along the optical axis, 0 where no terrain (the renderer's).
        camera: the camera model (raw pixel centres are undistorted as the renderer does).
        pose: the frame's camera pose.
        surface_height: ``(H, W)`` metres above the terrain at which each pixel's surface lies
            (a tree crown, a roof): the point is taken where the ray is that high above the
            ground point it meets, ``(1 - h / drop)`` of the way (``drop`` the ray's fall from
            the camera to the ground; level ground assumed there); NaN where the ray is never
            that high above the ground. None: on the terrain.
        earth_radius_m: radius of the curvature drop undone in ``height``.
        rays: ``R_render_cam @ (x, y, 1)`` of every pixel if already computed (a speed-up).

    Returns:
        the ground points (NaN where ``depth`` is 0 or not finite).
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != (camera.height, camera.width):
        raise ValueError(
            f"depth is {depth.shape} but the camera is {camera.height}x{camera.width} (rows x cols)"
        )
    hit = np.isfinite(depth) & (depth > 0)
    d = np.where(hit, depth, np.nan)
    p = (_render_rays(camera, pose) if rays is None else rays) * d[
        ..., None
    ]  # render-frame offsets (ground metres)
    if surface_height is not None:
        drop = -p[..., 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = 1.0 - np.asarray(surface_height, dtype=np.float64) / drop
        frac = np.where(frac > 0, frac, np.nan)
        p = p * frac[..., None]
    k = pose.scale_factor
    e = pose.position_map[0] + k * p[..., 0]
    n = pose.position_map[1] + k * p[..., 1]
    h = pose.position_map[2] + p[..., 2] + (p[..., 0] ** 2 + p[..., 1] ** 2) / (2 * earth_radius_m)
    return GroundPoints(e, n, h, hit)


def pixel_footprint(
    depth: np.ndarray, camera: CameraModel, pose: CameraPose, rays: np.ndarray | None = None
) -> np.ndarray:
    """Ground area of each pixel on level ground, m^2 (NaN where no terrain).

    ``a = depth^2 cos(theta) / (fx fy cos(i))``: the pixel's solid angle ``cos^3(theta) / (fx fy)``
    times the squared range ``(depth / cos(theta))^2``, over the cosine of the incidence ``i`` on
    a level surface (clamped at :data:`MIN_COS_INCIDENCE`).
    """
    depth = np.asarray(depth, dtype=np.float64)
    rays = _render_rays(camera, pose) if rays is None else rays
    norm = np.linalg.norm(rays, axis=-1)
    cos_theta = 1.0 / norm  # the ray (x, y, 1) against the axis (0, 0, 1)
    cos_inc = np.maximum(-rays[..., 2] / norm, MIN_COS_INCIDENCE)  # level ground, normal up
    d = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan)
    return d * d * cos_theta / (camera.fx * camera.fy * cos_inc)


def relief_factor(
    camera: CameraModel,
    pose: CameraPose,
    cell_area_m2: float,
    relief_m: float = RELIEF_M,
    rays: np.ndarray | None = None,
) -> np.ndarray:
    """``1 / (1 + (relief_m tan(i) / cell)^2)``: less weight where relief displaces the image.

    A tree crown or a roof ``relief_m`` high, seen at incidence ``i``, is labelled where the ray
    meets the ground behind it, ``relief_m tan(i)`` further away (the DEM has no canopy); at 1.0
    under the camera, 0.5 where that shift is one cell side.
    """
    rays = _render_rays(camera, pose) if rays is None else rays
    cos_inc = np.maximum(-rays[..., 2] / np.linalg.norm(rays, axis=-1), MIN_COS_INCIDENCE)
    shift = relief_m * np.sqrt(1.0 - cos_inc**2) / cos_inc
    return 1.0 / (1.0 + shift**2 / cell_area_m2)


def pixel_weights(
    depth: np.ndarray,
    camera: CameraModel,
    pose: CameraPose,
    cell_area_m2: float,
    confidence: np.ndarray | None = None,
    relief_m: float = RELIEF_M,
    resolution_power: float = 0.0,
    rays: np.ndarray | None = None,
) -> np.ndarray:
    """Evidence weight of each pixel: confidence x coverage x resolution (:mod:`autoseg.landcover_update`).

    Args:
        depth: ``(H, W)`` metres along the optical axis, 0 where no terrain.
        camera: the camera model.
        pose: the frame's camera pose.
        cell_area_m2: area of one land cover cell.
        confidence: ``(H, W)`` probability that the label is right, in ``[0, 1]``, or uint8
            ``x 255`` as ``confidence/<stem>.png`` stores it; None: 1 everywhere.
        relief_m: the uncertainty of the height of what a pixel shows (canopy, roofs, the
            DEM); a height error ``relief_m`` displaces its ground point by ``relief_m tan(i)``.
        resolution_power: ``p``: the weight is multiplied by ``(A / a)^p``, more for finer
            pixels (0: coverage x resolution as above).
        rays: ``R_render_cam @ (x, y, 1)`` of every pixel if already computed (a speed-up).

    Returns:
        float64 ``(H, W)``, 0 where no terrain.
    """
    rays = _render_rays(camera, pose) if rays is None else rays
    a = pixel_footprint(depth, camera, pose, rays)
    w = np.where(a <= cell_area_m2, a / cell_area_m2, cell_area_m2 / a)
    if resolution_power:  # more weight to finer pixels (within the cell: coverage^(1 - p))
        w = w * (cell_area_m2 / a) ** resolution_power
    if relief_m > 0:
        w = w * relief_factor(camera, pose, cell_area_m2, relief_m, rays)
    if confidence is not None:
        c = np.asarray(confidence)
        c = c.astype(np.float64) / 255.0 if c.dtype == np.uint8 else c.astype(np.float64)
        if c.shape != w.shape:
            raise ValueError(f"confidence is {c.shape}, the frame {w.shape}")
        w = w * c
    return np.nan_to_num(w, nan=0.0)
