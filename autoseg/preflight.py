"""Checks a run passes before its first frame: rasters open and lie under the flights, refiner.

``autoseg validate``, ``autoseg run`` and the campaign flow call these so that a campaign that
cannot be labelled fails once, in about a second, with one message naming the fix, instead of
after retries or once per frame batch.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rasterio
from pyproj import Transformer
from rasterio.errors import RasterioIOError

from autoseg.campaign import Campaign
from autoseg.errors import AutosegError, UserInputError, one_line
from autoseg.sources.local import RasterReadError

LAYERS = ("landcover", "elevation", "imagery")


@dataclass(frozen=True)
class RasterInfo:
    """What a local raster of ``sources:`` holds (for ``autoseg validate``'s listing)."""

    kind: str
    path: str
    crs: str
    size: tuple[int, int]
    bands: int
    #: trajectory id -> fraction of its poses over the raster's extent (land cover, elevation)
    coverage: dict[str, float] = field(default_factory=dict)


def _pose_coverage(campaign: Campaign, ds: rasterio.io.DatasetReader) -> dict[str, float]:
    """Fraction of each trajectory's poses (WGS84) that lie inside ``ds``'s extent."""
    to_raster = Transformer.from_crs("EPSG:4326", ds.crs, always_xy=True)
    b = ds.bounds
    out = {}
    for t in campaign.trajectories:
        x, y = to_raster.transform(np.asarray(t.poses.lon), np.asarray(t.poses.lat))
        inside = (x >= b.left) & (x <= b.right) & (y >= b.bottom) & (y <= b.top)
        out[t.id] = float(np.mean(inside)) if len(inside) else 0.0
    return out


def check_local_rasters(campaign: Campaign) -> list[RasterInfo]:
    """Open every local raster of ``campaign.yaml``'s ``sources``; check its CRS and coverage.

    Land cover and elevation must lie under some of every trajectory's poses (the flight path;
    views reach farther, which the terrain's coverage in ``terrain.json`` reports); a trajectory
    flown entirely outside a raster cannot be labelled.

    Raises:
        RasterReadError: a raster does not exist, cannot be read, has no CRS, or lies under none
            of a trajectory's poses; the message names the ``sources.<layer>`` entry and the fix.
    """
    infos = []
    for kind in LAYERS:
        cfg = getattr(campaign.config.sources, kind, None)
        if cfg is None or cfg.provider != "local" or not cfg.path:
            continue
        path = campaign.resolve(cfg.path)
        where = f"sources.{kind}.path in {campaign.root / 'campaign.yaml'}"
        if "://" not in path and not path.startswith("/vsi") and not Path(path).is_file():
            raise RasterReadError(
                f"{kind} raster {path} does not exist; fix {where} (relative paths start at "
                "the campaign folder)"
            )
        try:
            with rasterio.open(path) as ds:
                crs, size, bands = ds.crs, (ds.width, ds.height), ds.count
                coverage = _pose_coverage(campaign, ds) if crs and kind != "imagery" else {}
        except RasterioIOError as exc:
            raise RasterReadError(
                f"{kind} raster {path} cannot be read ({one_line(exc)}); it must be a GeoTIFF/COG "
                f"with a CRS and a geotransform, or fix {where}"
            ) from exc
        if crs is None:
            raise RasterReadError(
                f"{kind} raster {path} has no CRS; assign one (e.g. `gdal_edit.py -a_srs "
                "EPSG:32616 FILE`) or export it again with georeferencing"
            )
        outside = [tid for tid, f in coverage.items() if f == 0.0]
        if outside:
            raise RasterReadError(
                f"{kind} raster {path} lies under none of the poses of trajectory "
                f"{', '.join(outside)}; give a raster that covers the flights ({where}) or leave "
                "the trajectory out (--trajectory)"
            )
        infos.append(RasterInfo(kind, path, crs.to_string(), size, bands, coverage))
    return infos


def check_refiner(name: str, options: Mapping[str, Any] | None = None) -> None:
    """Build refiner ``name`` once with ``options``, so that one that cannot start fails here.

    Building loads what the refiner needs (SAM: its checkpoint, checked against the model type);
    SAM's model is cached per process, so the run that follows does not load it again.

    Raises:
        AutosegError: the refiner cannot start (missing checkpoint, missing dependency, bad
            options); the message names the fix.
    """
    from autoseg.refine.registry import make_refiner

    try:
        make_refiner(name, **dict(options or {}))
    except AutosegError:
        raise
    except (RuntimeError, ValueError, TypeError) as exc:
        raise UserInputError(f"refiner {name!r} cannot start: {one_line(exc)}") from exc
