"""Checks a run needs to pass before its first frame: local rasters open, the refiner starts.

``autoseg validate``, ``autoseg run`` and the campaign flow call these so that a campaign that
cannot be labelled fails once, in about a second, with one message naming the fix, instead of
after retries or once per frame batch.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rasterio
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


def check_local_rasters(campaign: Campaign) -> list[RasterInfo]:
    """Open every local raster of ``campaign.yaml``'s ``sources`` and check it has a CRS.

    Raises:
        RasterReadError: a raster does not exist, cannot be read, or has no CRS; the message names
            the ``sources.<layer>`` entry and the fix.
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
        infos.append(RasterInfo(kind, path, crs.to_string(), size, bands))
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
