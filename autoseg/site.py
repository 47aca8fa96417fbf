"""The site of a campaign: its UTM frame, the area its cameras can see, and its rasters.

``campaign -> sources -> terrain``: :func:`area_of_interest` takes the flights' footprint plus the
render window, :func:`layer_grid` picks a grid for each layer on the campaign's UTM CRS, and
:func:`load_terrain` reads land cover (nearest) and elevation (cubic) onto those grids through the
layer's provider and returns the :class:`~autoseg.terrain.SemanticTerrain` the projection uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, date, datetime, timedelta

import numpy as np
import rasterio
from rasterio.warp import transform_bounds

from autoseg.campaign import Campaign
from autoseg.config import CampaignError, SourceConfig
from autoseg.geo.utm import MapFrame, utm_crs_for
from autoseg.sources.base import GeoRaster, GridSpec, LayerKind, LayerRequest, RasterSource
from autoseg.sources.local import LocalSource

#: Default pixel size (m) where neither the campaign nor the source says.
DEFAULT_RESOLUTION_M: dict[LayerKind, float] = {"landcover": 10.0, "elevation": 10.0, "imagery": 1.0}

#: Default date window around the first frame: the land cover / imagery acquisition window.
DEFAULT_DATE_WINDOW_DAYS = 182


@dataclass(frozen=True)
class SiteFrame:
    """The campaign's map frame and the area of interest in it (UTM metres)."""

    map_frame: MapFrame
    bounds: tuple[float, float, float, float]
    first_time: float

    @property
    def crs(self) -> str:
        """The campaign's UTM CRS."""
        return self.map_frame.crs


def campaign_map_frame(campaign: Campaign) -> MapFrame:
    """The UTM zone of the campaign's first pose (one zone per campaign, see conventions)."""
    first = campaign.trajectories[0].poses
    return MapFrame(utm_crs_for(float(first.lat[0]), float(first.lon[0])))


def area_of_interest(campaign: Campaign, map_frame: MapFrame | None = None) -> SiteFrame:
    """Flights' footprint (every pose) grown by the render window's reach, in UTM."""
    frame = map_frame or campaign_map_frame(campaign)
    lat = np.concatenate([t.poses.lat for t in campaign.trajectories])
    lon = np.concatenate([t.poses.lon for t in campaign.trajectories])
    e, n = frame.to_map(lat, lon)
    terrain = campaign.config.terrain
    reach = math.hypot(terrain.forward_m, terrain.lateral_m / 2.0)
    bounds = (e.min() - reach, n.min() - reach, e.max() + reach, n.max() + reach)
    first_time = min(float(t.poses.t[0]) for t in campaign.trajectories)
    return SiteFrame(frame, tuple(float(b) for b in bounds), first_time)


def open_layer(campaign: Campaign, kind: LayerKind, cfg: SourceConfig) -> RasterSource:
    """The provider of one layer, with paths resolved against the campaign folder."""
    if cfg.provider == "local":
        assert cfg.path is not None
        bands = cfg.options.get("bands")
        return LocalSource(campaign.resolve(cfg.path), scheme=cfg.scheme, bands=bands)
    from autoseg.sources.registry import open_source  # providers with network clients

    options = cfg.options
    options.pop("resolution_m", None)
    return open_source(cfg.provider, **options)


def _native_footprint(source: RasterSource, crs: str) -> tuple[tuple[float, float, float, float], float] | None:
    """Bounds (in ``crs``) and pixel size in metres of a local raster; None for services."""
    if not isinstance(source, LocalSource):
        return None
    try:
        with rasterio.open(source.path) as ds:
            if ds.crs is None:
                return None
            bounds = transform_bounds(ds.crs, crs, *ds.bounds, densify_pts=21)
            if ds.crs.is_geographic:
                lat = 0.5 * (ds.bounds.bottom + ds.bounds.top)
                size = abs(ds.res[1]) * 111_320.0
                size = min(size, abs(ds.res[0]) * 111_320.0 * math.cos(math.radians(lat)))
                size = round(size, 1) or size  # a 10 m product in degrees is ~9.9997 m: use 10
            else:
                size = min(abs(ds.res[0]), abs(ds.res[1])) * ds.crs.linear_units_factor[1]
            return bounds, float(size)
    except rasterio.errors.RasterioIOError:
        return None  # LocalSource.read raises the clear error


def layer_grid(
    site: SiteFrame, kind: LayerKind, cfg: SourceConfig, source: RasterSource
) -> GridSpec:
    """The grid a layer is read onto: the area of interest clipped to the raster's footprint."""
    native = _native_footprint(source, site.crs)
    resolution = cfg.resolution_m or (native[1] if native else DEFAULT_RESOLUTION_M[kind])
    xmin, ymin, xmax, ymax = site.bounds
    if native:
        nb = native[0]
        xmin, ymin, xmax, ymax = max(xmin, nb[0]), max(ymin, nb[1]), min(xmax, nb[2]), min(ymax, nb[3])
        if xmin >= xmax or ymin >= ymax:
            raise CampaignError(
                f"{kind} raster {getattr(source, 'path', '')} does not overlap the flights' area "
                f"{site.bounds} ({site.crs}); check that the raster covers the site"
            )
    # snap to the resolution so that grids are reproducible between runs
    xmin = math.floor(xmin / resolution) * resolution
    ymin = math.floor(ymin / resolution) * resolution
    xmax = math.ceil(xmax / resolution) * resolution
    ymax = math.ceil(ymax / resolution) * resolution
    return GridSpec(site.crs, (xmin, ymin, xmax, ymax), float(resolution))


def default_date_window(first_time: float) -> tuple[date, date]:
    """Half a year either side of the first pose time (UNIX seconds; small values: today)."""
    if first_time < 10 * 365 * 86400:  # not an absolute time: take a recent window
        centre = datetime.now(UTC).date()
    else:
        centre = datetime.fromtimestamp(first_time, UTC).date()
    span = timedelta(days=DEFAULT_DATE_WINDOW_DAYS)
    return centre - span, centre + span


def read_layer(campaign: Campaign, site: SiteFrame, kind: LayerKind) -> GeoRaster:
    """Read one layer of ``campaign.yaml``'s ``sources`` onto its grid on the UTM CRS."""
    cfg = getattr(campaign.config.sources, kind)
    if cfg is None:
        raise CampaignError(f"campaign.yaml has no sources.{kind}")
    source = open_layer(campaign, kind, cfg)
    grid = layer_grid(site, kind, cfg, source)
    request = LayerRequest(kind=kind, grid=grid, date_window=default_date_window(site.first_time))
    raster = source.read(request)
    if kind == "landcover":
        if raster.scheme is None:
            raster.scheme = cfg.scheme
        valid = raster.data[0] != 255
        if not valid.any():
            raise CampaignError(f"land cover from {cfg.provider} holds no valid pixel over the site")
    elif kind == "elevation" and not np.isfinite(raster.data[0]).any():
        raise CampaignError(f"elevation from {cfg.provider} holds no valid pixel over the site")
    return raster


TERRAIN_FILES = ("landcover.tif", "elevation.tif", "terrain.json")


def _write_geotiff(path, raster: GeoRaster, dtype: str, nodata: float | int) -> None:
    """Write a single-band tiled GeoTIFF atomically (temp name, then rename)."""
    import os
    import tempfile

    path = str(path)
    fd, tmp = tempfile.mkstemp(suffix=".tif", dir=os.path.dirname(path))
    os.close(fd)
    try:
        rows, cols = raster.shape
        profile = dict(
            driver="GTiff", width=cols, height=rows, count=1, dtype=dtype, crs=raster.crs,
            transform=raster.transform, nodata=nodata, tiled=True, blockxsize=256, blockysize=256,
            compress="deflate",
        )
        with rasterio.open(tmp, "w", **profile) as dst:
            dst.write(raster.data[0].astype(dtype), 1)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def terrain_key(campaign: Campaign, site: SiteFrame) -> str:
    """A stable key of the prepared terrain: both layers' source keys and grids."""
    import hashlib

    parts = [site.crs]
    for kind in ("landcover", "elevation"):
        cfg = getattr(campaign.config.sources, kind)
        source = open_layer(campaign, kind, cfg)
        grid = layer_grid(site, kind, cfg, source)
        request = LayerRequest(kind=kind, grid=grid, date_window=default_date_window(site.first_time))
        parts.append(f"{kind}:{source.cache_key(request)}:{grid}:{cfg.scheme}")
    return hashlib.sha256("|".join(parts).encode()).hexdigest()[:20]


def prepare_terrain(campaign: Campaign, cache_dir, *, site: SiteFrame | None = None):
    """Read both layers onto the campaign's UTM grids and store them under ``cache_dir/<key>``.

    Reuses what exists: a second run over the same area with the same sources reads nothing.
    Returns the folder holding ``landcover.tif``, ``elevation.tif`` and ``terrain.json``.
    """
    import json
    from pathlib import Path

    site = site or area_of_interest(campaign)
    folder = Path(cache_dir) / "terrain" / terrain_key(campaign, site)
    if all((folder / f).exists() for f in TERRAIN_FILES):
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    landcover = read_layer(campaign, site, "landcover")
    elevation = read_layer(campaign, site, "elevation")
    _write_geotiff(folder / "landcover.tif", landcover, "uint8", 255)
    _write_geotiff(folder / "elevation.tif", elevation, "float32", float("nan"))
    meta = {
        "crs": site.crs,
        "bounds": site.bounds,
        "landcover_scheme": landcover.scheme,
        "landcover_resolution_m": landcover.resolution,
        "elevation_resolution_m": elevation.resolution,
        "landcover_coverage": float((landcover.data[0] != 255).mean()),
        "elevation_coverage": float(np.isfinite(elevation.data[0]).mean()),
    }
    tmp = folder / "terrain.json.tmp"
    tmp.write_text(json.dumps(meta, indent=2))
    tmp.replace(folder / "terrain.json")
    return folder


def load_prepared_terrain(folder):
    """The :class:`~autoseg.terrain.SemanticTerrain` and metadata stored by :func:`prepare_terrain`."""
    import json
    from pathlib import Path

    from autoseg.terrain import SemanticTerrain

    folder = Path(folder)
    meta = json.loads((folder / "terrain.json").read_text())
    rasters = {}
    for kind in ("landcover", "elevation"):
        with rasterio.open(folder / f"{kind}.tif") as ds:
            data = ds.read(1)
            rasters[kind] = GeoRaster(
                data=data[None], transform=ds.transform, crs=meta["crs"], nodata=ds.nodata,
                scheme=meta["landcover_scheme"] if kind == "landcover" else None,
            )
    return SemanticTerrain.from_rasters(rasters["landcover"], rasters["elevation"]), meta
