"""The semantic terrain (land cover + elevation on the campaign's UTM grid) and its render mesh.

:class:`SemanticTerrain` holds both rasters on the map frame (see docs/conventions.md) and samples
them: heights bilinearly (NaN outside or next to nodata), classes by nearest pixel (255 outside).
It may also hold a **detail layer**: a finer land cover over part of the area (e.g. the dense CRF's
1 m refinement over the imagery's footprint, :mod:`autoseg.crf`), on its own grid, same CRS and
class scheme as the base. Class lookups consult the detail layer first and fall back to the base
land cover where the detail layer has no class (outside its footprint or nodata), so the far field
keeps the base classes and nothing known becomes unknown.

:func:`build_mesh` builds, per frame, a camera-facing triangle mesh in the render frame: a **polar
grid around the camera's nadir** (``n_range`` rings x ``n_lateral + 1`` azimuths) restricted to the
horizontal sector the camera can see and clipped to a window of ``forward_m`` ahead,
``backward_m`` behind and ``lateral_m`` across (in the heading of the optical axis). Ring radii grow
geometrically from ``near_spacing_m`` (full raster resolution) at the nadir to the window's far
corner, so the mesh is fine where the camera looks close and coarse far away (the paper's
250 x 200 points for 10 km x 8 km). The rings are spent only over the distances at which terrain
can be seen (bounded with a block min/max of the DEM and the rays' elevation extremes). When the
nadir or the zenith is inside the field of view (steep views, straight down), the sector is the
full circle. Rings beyond the window edge are
clamped to it (degenerate triangles, harmless), so the index buffer is static.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
from affine import Affine

from autoseg.geo.camera import CameraModel
from autoseg.geo.pose import EARTH_RADIUS_M, CameraPose, render_to_map_xy

NODATA_CLASS = 255


def _north_up(transform: Affine, what: str) -> None:
    if transform.b != 0 or transform.d != 0 or transform.a <= 0 or transform.e >= 0:
        raise ValueError(
            f"{what} transform {tuple(transform)[:6]} is not a north-up grid; reproject the raster "
            "onto the campaign's UTM grid first (autoseg.sources)"
        )


@dataclass
class SemanticTerrain:
    """Land cover and elevation on the campaign's map frame.

    Attributes:
        landcover: uint8 ``(rows, cols)`` class ids, 255 = nodata.
        landcover_transform: affine transform of ``landcover`` (pixel corners, rasterio style).
        elevation: float32 ``(rows, cols)`` orthometric heights in metres, NaN = nodata.
        elevation_transform: affine transform of ``elevation``.
        crs: the map frame CRS (the campaign's UTM zone), same for both rasters.
        detail: optional finer uint8 ``(rows, cols)`` land cover over part of the area, in the
            same class scheme as ``landcover``, 255 = no detail there (the base is used).
        detail_transform: affine transform of ``detail`` (north-up, same CRS).
    """

    landcover: np.ndarray
    landcover_transform: Affine
    elevation: np.ndarray
    elevation_transform: Affine
    crs: str
    detail: np.ndarray | None = None
    detail_transform: Affine | None = None

    def __post_init__(self) -> None:
        lc = np.asarray(self.landcover)
        if lc.ndim == 3 and lc.shape[0] == 1:
            lc = lc[0]
        if lc.ndim != 2 or lc.dtype != np.uint8:
            raise ValueError(
                f"landcover must be a uint8 (rows, cols) array, got {lc.dtype} {lc.shape}"
            )
        el = np.asarray(self.elevation)
        if el.ndim == 3 and el.shape[0] == 1:
            el = el[0]
        if el.ndim != 2 or not np.issubdtype(el.dtype, np.floating):
            raise ValueError(
                "elevation must be a float (rows, cols) array with NaN nodata, "
                f"got {el.dtype} {el.shape}"
            )
        self.landcover = np.ascontiguousarray(lc)
        self.elevation = np.ascontiguousarray(el, dtype=np.float32)
        _north_up(self.landcover_transform, "landcover")
        _north_up(self.elevation_transform, "elevation")
        if (self.detail is None) != (self.detail_transform is None):
            raise ValueError("give both detail and detail_transform, or neither")
        if self.detail is not None:
            d = np.asarray(self.detail)
            if d.ndim == 3 and d.shape[0] == 1:
                d = d[0]
            if d.ndim != 2 or d.dtype != np.uint8:
                raise ValueError(
                    f"detail land cover must be a uint8 (rows, cols) array, got {d.dtype} {d.shape}"
                )
            self.detail = np.ascontiguousarray(d)
            _north_up(self.detail_transform, "detail land cover")  # type: ignore[arg-type]

    @classmethod
    def from_rasters(cls, landcover, elevation, detail=None) -> SemanticTerrain:
        """Build from :class:`autoseg.sources.base.GeoRaster` layers on the same CRS.

        Land cover band 0 is the class raster; its ``nodata`` value (if not 255) becomes 255.
        Elevation band 0; its ``nodata`` value (if any) becomes NaN. ``detail``: an optional finer
        land cover (same scheme as ``landcover``), nodata handled like the land cover's.
        """
        from pyproj import CRS

        if CRS.from_user_input(landcover.crs) != CRS.from_user_input(elevation.crs):
            raise ValueError(
                f"land cover CRS {landcover.crs!r} differs from elevation CRS {elevation.crs!r}; "
                "reproject both onto the campaign's UTM grid first"
            )
        lc = _class_band(landcover, "land cover")
        el = np.asarray(elevation.data, dtype=np.float32)
        el = el[0] if el.ndim == 3 else el
        if elevation.nodata is not None and not np.isnan(elevation.nodata):
            el = np.where(el == np.float32(elevation.nodata), np.float32(np.nan), el)
        det, det_t = None, None
        if detail is not None:
            if CRS.from_user_input(detail.crs) != CRS.from_user_input(landcover.crs):
                raise ValueError(
                    f"detail land cover CRS {detail.crs!r} differs from the land cover CRS "
                    f"{landcover.crs!r}; reproject it onto the campaign's UTM CRS first"
                )
            det, det_t = _class_band(detail, "detail land cover"), detail.transform
        return cls(lc, landcover.transform, el, elevation.transform, str(landcover.crs), det, det_t)

    @property
    def has_detail(self) -> bool:
        """Whether a detail land cover layer is present."""
        return self.detail is not None

    @property
    def landcover_resolution(self) -> float:
        """Land cover pixel size, metres."""
        return float(self.landcover_transform.a)

    @property
    def elevation_resolution(self) -> float:
        """Elevation pixel size, metres."""
        return float(self.elevation_transform.a)

    def sample_height(self, e: np.ndarray, n: np.ndarray) -> np.ndarray:
        """Bilinear orthometric height at map points (vectorised), NaN outside or next to nodata.

        Pixel values sit at pixel centres; points between the outermost centres and the raster
        edge take the edge values (clamped).
        """
        t = self.elevation_transform
        e = np.asarray(e, dtype=np.float64)
        n = np.asarray(n, dtype=np.float64)
        col = (e - t.c) / t.a - 0.5
        row = (n - t.f) / t.e - 0.5
        rows, cols = self.elevation.shape
        inside = (col >= -0.5) & (col <= cols - 0.5) & (row >= -0.5) & (row <= rows - 0.5)
        col = np.clip(col, 0.0, cols - 1.0)
        row = np.clip(row, 0.0, rows - 1.0)
        c0 = np.minimum(col.astype(np.intp), max(cols - 2, 0))
        r0 = np.minimum(row.astype(np.intp), max(rows - 2, 0))
        fc = col - c0
        fr = row - r0
        z = self.elevation.ravel()
        i00 = r0 * cols + c0
        dc = 1 if cols > 1 else 0
        dr = cols if rows > 1 else 0
        z00 = z.take(i00)
        z01 = z.take(i00 + dc)
        z10 = z.take(i00 + dr)
        z11 = z.take(i00 + dr + dc)
        top = z00 + (z01 - z00) * fc
        h = top + ((z10 + (z11 - z10) * fc) - top) * fr
        return np.where(inside, h, np.nan)

    def sample_class(self, e: np.ndarray, n: np.ndarray) -> np.ndarray:
        """Land cover id (nearest pixel) at map points (vectorised), 255 outside the raster.

        Where a detail layer holds a class it wins; elsewhere the base land cover's id.
        """
        base = _nearest(self.landcover, self.landcover_transform, e, n)
        if self.detail is None:
            return base
        fine = _nearest(self.detail, self.detail_transform, e, n)  # type: ignore[arg-type]
        return np.where(fine != NODATA_CLASS, fine, base)

    @cached_property
    def known_class(self) -> np.ndarray:
        """Land cover with 255 also where the elevation is unknown (used per rendered pixel).

        Computed once per terrain. Where the DEM has no NaN this is a cheap extent test; otherwise
        the DEM is sampled (bilinearly, as the mesh is) at every land cover pixel centre.
        """
        return self._known(self.landcover, self.landcover_transform)

    @cached_property
    def known_detail(self) -> np.ndarray | None:
        """The detail layer with 255 also where the elevation is unknown (None without one)."""
        if self.detail is None:
            return None
        return self._known(self.detail, self.detail_transform)  # type: ignore[arg-type]

    def _known(self, raster: np.ndarray, t: Affine) -> np.ndarray:
        """``raster`` (on transform ``t``) with 255 where the elevation is unknown."""
        rows, cols = raster.shape
        out = raster.copy()
        e = t.c + (np.arange(cols) + 0.5) * t.a
        n = t.f + (np.arange(rows) + 0.5) * t.e
        if not np.isnan(self.elevation).any():
            te = self.elevation_transform
            er, ec = self.elevation.shape
            col_ok = (e >= te.c) & (e <= te.c + ec * te.a)
            row_ok = (n <= te.f) & (n >= te.f + er * te.e)
            out[~(row_ok[:, None] & col_ok[None, :])] = NODATA_CLASS
            return out
        for r in range(0, rows, 512):  # row blocks bound the memory; not a per-pixel loop
            nn = np.broadcast_to(n[r : r + 512, None], (min(512, rows - r), cols))
            ee = np.broadcast_to(e[None, :], nn.shape)
            out[r : r + 512][np.isnan(self.sample_height(ee, nn))] = NODATA_CLASS
        return out

    @cached_property
    def _height_blocks(self) -> tuple[int, np.ndarray, np.ndarray]:
        """``(block, max, min)``: NaN-aware max/min elevation over ``block x block`` DEM pixels."""
        b = 64
        rows, cols = self.elevation.shape
        pr, pc = -rows % b, -cols % b
        z = np.pad(self.elevation, ((0, pr), (0, pc)), constant_values=np.nan)
        z = z.reshape(z.shape[0] // b, b, z.shape[1] // b, b)
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN blocks stay NaN
            return b, np.nanmax(z, axis=(1, 3)), np.nanmin(z, axis=(1, 3))

    def height_range(
        self, e_min: float, n_min: float, e_max: float, n_max: float
    ) -> tuple[float, float]:
        """Conservative ``(min, max)`` known elevation over a map box (NaN, NaN if none known)."""
        b, hmax, hmin = self._height_blocks
        t = self.elevation_transform
        rows, cols = self.elevation.shape
        if e_max < t.c or e_min > t.c + cols * t.a or n_min > t.f or n_max < t.f + rows * t.e:
            return float("nan"), float("nan")
        c0 = int(np.clip(np.floor((e_min - t.c) / t.a / b), 0, hmax.shape[1] - 1))
        c1 = int(np.clip(np.floor((e_max - t.c) / t.a / b), 0, hmax.shape[1] - 1))
        r0 = int(np.clip(np.floor((n_max - t.f) / t.e / b), 0, hmax.shape[0] - 1))
        r1 = int(np.clip(np.floor((n_min - t.f) / t.e / b), 0, hmax.shape[0] - 1))
        top = hmax[r0 : r1 + 1, c0 : c1 + 1]
        bottom = hmin[r0 : r1 + 1, c0 : c1 + 1]
        if not np.isfinite(top).any():
            return float("nan"), float("nan")
        return float(np.nanmin(bottom)), float(np.nanmax(top))

    def sample_known_class(self, e: np.ndarray, n: np.ndarray) -> np.ndarray:
        """Like :meth:`sample_class`, but 255 where the elevation is unknown too."""
        base = _nearest(self.known_class, self.landcover_transform, e, n)
        if self.detail is None:
            return base
        fine = _nearest(self.known_detail, self.detail_transform, e, n)  # type: ignore[arg-type]
        return np.where(fine != NODATA_CLASS, fine, base)


def _class_band(raster, what: str) -> np.ndarray:
    """Band 0 of a class :class:`GeoRaster` as uint8 with 255 nodata."""
    lc = np.asarray(raster.data)
    lc = lc[0] if lc.ndim == 3 else lc
    if raster.nodata is not None and raster.nodata != NODATA_CLASS:
        lc = np.where(lc == raster.nodata, NODATA_CLASS, lc)
    if lc.dtype != np.uint8:
        if np.nanmax(lc) > 255 or np.nanmin(lc) < 0:
            raise ValueError(f"{what} ids must fit in uint8 (0-254, 255 = nodata)")
        lc = lc.astype(np.uint8)
    return lc


def _nearest(raster: np.ndarray, t: Affine, e: np.ndarray, n: np.ndarray) -> np.ndarray:
    e = np.asarray(e)
    n = np.asarray(n)
    col = np.floor((e - t.c) * (1.0 / t.a)).astype(np.intp)
    row = np.floor((n - t.f) * (1.0 / t.e)).astype(np.intp)
    rows, cols = raster.shape
    inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
    out = raster[np.where(inside, row, 0), np.where(inside, col, 0)]
    return np.where(inside, out, np.uint8(NODATA_CLASS)).astype(np.uint8)


@dataclass(frozen=True)
class MeshSpec:
    """Size and sampling of the per-frame terrain mesh.

    Attributes:
        forward_m: window length ahead of the camera (along the optical axis' heading), metres.
        lateral_m: window width across the heading (centred on the camera), metres.
        n_range: number of range rings (from the nadir to the window's far corner).
        n_lateral: number of azimuth intervals across the visible sector (``n_lateral + 1``
            azimuths).
        near_spacing_m: ring spacing at the nadir; default: the finer raster resolution.
        backward_m: window length behind the camera; default ``lateral_m / 2`` (what a steep or
            rolled camera may see under and behind itself).
        sector_margin: extra azimuth intervals added on each side of the visible sector.
    """

    forward_m: float = 10_000.0
    lateral_m: float = 8_000.0
    n_range: int = 250
    n_lateral: int = 200
    near_spacing_m: float | None = None
    backward_m: float | None = None
    sector_margin: int = 2

    def __post_init__(self) -> None:
        if self.forward_m <= 0 or self.lateral_m <= 0:
            raise ValueError("MeshSpec forward_m and lateral_m must be positive metres")
        if self.n_range < 3 or self.n_lateral < 2:
            raise ValueError("MeshSpec needs n_range >= 3 and n_lateral >= 2")
        if self.near_spacing_m is not None and self.near_spacing_m <= 0:
            raise ValueError("MeshSpec near_spacing_m must be positive (or None for the default)")


@dataclass
class TerrainMesh:
    """A terrain mesh in one pose's render frame.

    Attributes:
        vertices: float32 ``(N, 3)`` render-frame vertices (metres; camera at the origin).
        faces: int32 ``(M, 3)`` vertex indices (static for a given spec).
        face_class: uint8 ``(M,)`` land cover id at each face centroid; 255 where the class is
            nodata or a vertex height is unknown.
        pose: the pose whose render frame the vertices are in.
        terrain: the terrain the mesh was sampled from (the renderer looks classes up in it per
            pixel, so labels keep the raster's full resolution however coarse the mesh is).
        min_height: lowest known terrain height (map frame, metres) among the vertices; NaN if none.
        min_distance: smallest vertex distance from the camera, metres.
        max_distance: largest vertex distance from the camera, metres.
        near_spacing: ring spacing at the nadir, metres.
        vertex_known: bool ``(N,)``, whether each vertex's height came from the DEM.
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_class: np.ndarray
    pose: CameraPose
    terrain: SemanticTerrain | None = None
    min_height: float = float("nan")
    min_distance: float = 0.0
    max_distance: float = 0.0
    near_spacing: float = 0.0
    vertex_known: np.ndarray | None = field(default=None, repr=False)


@lru_cache(maxsize=8)
def _grid_faces(n_range: int, n_az: int) -> np.ndarray:
    """Static triangle index buffer of an ``n_range x n_az`` vertex grid (row-major)."""
    j, i = np.mgrid[0 : n_range - 1, 0 : n_az - 1]
    a = (j * n_az + i).ravel()
    b = a + n_az
    quads = np.stack([a, b, b + 1, a, b + 1, a + 1], axis=1).reshape(-1, 3)
    out = quads.astype(np.int32)
    out.setflags(write=False)
    return out


def ring_radii(near_spacing: float, far: float, n: int) -> np.ndarray:
    """``n`` radii from 0 to ``far``, spacing ``near_spacing`` at 0 growing geometrically."""
    if near_spacing * (n - 1) >= far:
        return np.linspace(0.0, far, n)
    lo, hi = 1.0 + 1e-12, 2.0
    target = far / near_spacing
    for _ in range(80):  # bisection on a scalar ratio q: (q^(n-1) - 1) / (q - 1) = far / s
        q = 0.5 * (lo + hi)
        if (q ** (n - 1) - 1.0) / (q - 1.0) > target:
            hi = q
        else:
            lo = q
    q = 0.5 * (lo + hi)
    r = near_spacing * (q ** np.arange(n) - 1.0) / (q - 1.0)
    r *= far / r[-1]
    return r


@lru_cache(maxsize=16)
def _fov_outline(camera: CameraModel) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Undistorted rays ``(x, y, 1)`` of the image border and the bounding box of all pixels."""
    xy = camera.normalized_pixel_grid()
    edge = np.concatenate([xy[0], xy[-1], xy[:, 0], xy[:, -1]])
    lo = xy.reshape(-1, 2).min(axis=0)
    hi = xy.reshape(-1, 2).max(axis=0)
    return np.column_stack([edge, np.ones(len(edge))]), (lo[0], lo[1], hi[0], hi[1])


def _view_sector(camera: CameraModel, pose: CameraPose) -> tuple[float, float, float, float, float]:
    """Horizontal sector seen by the camera: ``(start azimuth, width, heading, sin_lo, sin_hi)``.

    Azimuths (radians) are mathematical angles in the render frame (from +x = grid east,
    counter-clockwise); ``sin_lo, sin_hi`` bound the sine of the rays' elevation angles (-1 / +1
    when the nadir / zenith is in view).
    """
    edge_rays, (xmin, ymin, xmax, ymax) = _fov_outline(camera)
    r = pose.R_render_cam
    rays = edge_rays @ r.T
    axis = r[:, 2]
    horiz = np.hypot(axis[0], axis[1])
    if horiz > 0.05:
        heading = float(np.arctan2(axis[1], axis[0]))
    else:  # looking (nearly) straight up or down: the top of the image is "ahead"
        up = -r[:, 1] * np.sign(-axis[2])
        heading = float(np.arctan2(up[1], up[0]))
    # elevation extremes lie on the border unless the nadir / zenith is inside the view
    sin_el = rays[:, 2] / np.linalg.norm(rays, axis=1)
    sin_lo, sin_hi = float(sin_el.min()), float(sin_el.max())
    full = False
    # Nadir / zenith inside the (bounding box of the) field of view: the full circle.
    for sign, vertical in ((-1.0, np.array([0.0, 0.0, -1.0])), (1.0, np.array([0.0, 0.0, 1.0]))):
        v = r.T @ vertical
        if v[2] > 1e-9:
            x, y = v[0] / v[2], v[1] / v[2]
            if xmin <= x <= xmax and ymin <= y <= ymax:
                full = True
                if sign < 0:
                    sin_lo = -1.0
                else:
                    sin_hi = 1.0
    if full:
        return heading - np.pi, 2.0 * np.pi, heading, sin_lo, sin_hi
    az = np.arctan2(rays[:, 1], rays[:, 0])
    centre = float(np.arctan2(np.sin(az).mean(), np.cos(az).mean()))
    rel = np.angle(np.exp(1j * (az - centre)))
    lo, hi = float(rel.min()), float(rel.max())
    if hi - lo >= np.pi * 1.999:
        return heading - np.pi, 2.0 * np.pi, heading, sin_lo, sin_hi
    return centre + lo, hi - lo, heading, sin_lo, sin_hi


def _visible_range(
    sin_lo: float, sin_hi: float, dh_top: float, dh_bottom: float, far: float
) -> tuple[float, float]:
    """Horizontal distances between which the camera can meet terrain.

    ``dh_top`` / ``dh_bottom``: camera height above the highest / lowest terrain in the window.
    Rays descend at most ``asin(-sin_lo)``, so nothing nearer than ``dh_top / tan`` of that is
    seen; the shallowest ray is below the lowest terrain (curvature included) beyond the far bound.
    """
    near = 0.0
    if dh_top > 0 and sin_lo < 0 and sin_lo > -1.0:
        near = 0.9 * dh_top * np.sqrt(1.0 - sin_lo**2) / -sin_lo
    far_vis = far
    if dh_bottom > 0 and sin_hi < 0:
        tan = -sin_hi / np.sqrt(1.0 - sin_hi**2)
        disc = tan * tan - 2.0 * dh_bottom / EARTH_RADIUS_M
        if disc > 0:  # where the ray meets the (curved) lowest terrain
            far_vis = min(far, 1.1 * EARTH_RADIUS_M * (tan - np.sqrt(disc)) + 10.0)
    return min(near, far_vis), far_vis


def build_mesh(
    terrain: SemanticTerrain,
    pose: CameraPose,
    camera: CameraModel,
    spec: MeshSpec = MeshSpec(),
    *,
    curvature: bool = True,
) -> TerrainMesh:
    """Build the camera-facing terrain mesh of one frame (see the module docstring).

    Args:
        terrain: land cover + elevation on the map frame.
        pose: the camera pose; vertices are in its render frame.
        camera: the camera model (its field of view sets the azimuth sector).
        spec: window size and sampling.
        curvature: apply the Earth-curvature drop (conventions); on by default.

    Returns:
        the :class:`TerrainMesh`. Vertices with unknown height are put at the lowest known height
        (so that they still hide what is behind them) and their faces get class 255.
    """
    if pose.crs and terrain.crs and pose.crs != terrain.crs:
        from pyproj import CRS

        if CRS.from_user_input(pose.crs) != CRS.from_user_input(terrain.crs):
            raise ValueError(
                f"pose map frame {pose.crs!r} differs from the terrain CRS {terrain.crs!r}"
            )
    near = spec.near_spacing_m or min(terrain.landcover_resolution, terrain.elevation_resolution)
    backward = spec.lateral_m / 2 if spec.backward_m is None else spec.backward_m
    half = spec.lateral_m / 2
    start, width, heading, sin_lo, sin_hi = _view_sector(camera, pose)
    n_az = spec.n_lateral + 1
    if width < 2 * np.pi:
        step = width / spec.n_lateral
        m = spec.sector_margin * step
        width = min(width + 2 * m, 2 * np.pi)
        start -= m
    theta = start + width * np.linspace(0.0, 1.0, n_az)
    # distance from the nadir to the window edge along each azimuth
    phi = theta - heading
    ca, sa = np.cos(phi), np.sin(phi)
    with np.errstate(divide="ignore"):
        t_along = np.where(ca > 0, spec.forward_m / ca, backward / -ca)
        t_across = np.where(sa != 0, half / np.abs(sa), np.inf)
    rmax = np.minimum(t_along, t_across)
    far = float(rmax.max())
    # rings only where terrain can be seen (all n_range rings spent there)
    ends_x = np.concatenate([[0.0], rmax * np.cos(theta)])
    ends_y = np.concatenate([[0.0], rmax * np.sin(theta)])
    be, bn = render_to_map_xy(ends_x, ends_y, pose)
    h_lo, h_hi = terrain.height_range(be.min(), bn.min(), be.max(), bn.max())
    r_lo, r_hi = 0.0, far
    if np.isfinite(h_hi):
        r_lo, r_hi = _visible_range(sin_lo, sin_hi, pose.height - h_hi, pose.height - h_lo, far)
    radii = r_lo + ring_radii(near, r_hi - r_lo, spec.n_range)
    r = np.minimum(radii[:, None], rmax[None, :])  # (n_range, n_az)
    x = (r * np.cos(theta)[None, :]).ravel()
    y = (r * np.sin(theta)[None, :]).ravel()
    e, n = render_to_map_xy(x, y, pose)
    h = terrain.sample_height(e, n)
    known = np.isfinite(h)
    min_h = float(h[known].min()) if known.any() else float("nan")
    h = np.where(known, h, min_h if known.any() else 0.0)
    z = h - pose.position_map[2]
    if curvature:
        z -= (x * x + y * y) / (2.0 * EARTH_RADIUS_M)
    vertices = np.column_stack([x, y, z]).astype(np.float32)
    faces = _grid_faces(spec.n_range, n_az)
    # class of both triangles of a grid cell: the land cover at the cell's centre
    eg = e.reshape(spec.n_range, n_az)
    ng = n.reshape(spec.n_range, n_az)
    kg = known.reshape(spec.n_range, n_az)
    cell_class = terrain.sample_class(
        0.5 * (eg[:-1, :-1] + eg[1:, 1:]), 0.5 * (ng[:-1, :-1] + ng[1:, 1:])
    )
    cell_known = kg[:-1, :-1] & kg[1:, :-1] & kg[:-1, 1:] & kg[1:, 1:]
    cell_class[~cell_known] = NODATA_CLASS
    face_class = np.repeat(cell_class.ravel(), 2)
    dist = np.sqrt(x * x + y * y + z * z)
    return TerrainMesh(
        vertices=vertices,
        faces=faces,
        face_class=face_class,
        pose=pose,
        terrain=terrain,
        min_height=min_h,
        min_distance=float(dist.min()),
        max_distance=float(dist.max()),
        near_spacing=float(radii[1] - radii[0]),
        vertex_known=known,
    )
