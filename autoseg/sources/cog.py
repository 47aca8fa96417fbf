"""The files of a raster cache entry: the layer as a COG, its probabilities beside it, read back.

:func:`write_cog` writes a :class:`~autoseg.sources.base.GeoRaster` (probabilities first, to
:func:`probs_path`, so that the main file's presence means the entry is whole; atomic, through
:func:`autoseg.outputs.geotiff.geotiff_writer`, 512 px blocks, no overviews); :func:`read_cog`
reads it back, with the ``autoseg_*`` tags (scheme, coverage, provenance). The cache itself
(keys, locks, sidecars) is :mod:`autoseg.sources.cache`, which re-exports these names.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import rasterio
from affine import Affine

from autoseg.outputs.geotiff import geotiff_writer
from autoseg.sources.base import GeoRaster


def probs_path(path: Path | str) -> Path:
    """Where the probabilities of the layer at ``path`` live."""
    p = Path(path)
    return p.with_name(p.stem + ".probs.tif")


def write_cog(path: Path, raster: GeoRaster, tags: dict[str, Any] | None = None) -> None:
    """Write ``raster`` as a COG at ``path`` (atomic: temporary file, then rename).

    Probabilities, if any, go to :func:`probs_path` (band descriptions = ``band_names``), written
    first so that the main file's presence means the entry is whole.
    """
    if raster.probabilities is not None:
        probs = np.asarray(raster.probabilities, dtype=np.float32)
        with _tiled_writer(
            probs_path(path),
            probs.shape[0],
            np.float32,
            float("nan"),
            raster.crs,
            raster.transform,
            raster.shape,
            raster.band_names,
            None,
        ) as ds:
            ds.write(probs)
    names = () if raster.probabilities is not None else raster.band_names
    with _tiled_writer(
        path,
        raster.data.shape[0],
        raster.data.dtype,
        raster.nodata,
        raster.crs,
        raster.transform,
        raster.shape,
        names,
        tags,
    ) as ds:
        ds.write(raster.data)


@contextlib.contextmanager
def _tiled_writer(
    path: Path,
    count: int,
    dtype: npt.DTypeLike,
    nodata: float | int | None,
    crs: str,
    transform: Affine,
    shape: tuple[int, int],
    band_names: Sequence[str] = (),
    tags: dict[str, Any] | None = None,
) -> Iterator[rasterio.io.DatasetWriter]:
    """The cache's COG, atomic: :func:`autoseg.outputs.geotiff.geotiff_writer`, 512 px blocks.

    No overviews; float bands get NaN nodata.
    """
    nd = None if nodata is None or (isinstance(nodata, float) and np.isnan(nodata)) else nodata
    if np.dtype(dtype).kind == "f":
        nd = float("nan")
    with geotiff_writer(
        path, count=count, dtype=dtype, shape=shape, crs=crs, transform=transform, nodata=nd,
        block=512, band_names=band_names, tags=tags, cog=True,
    ) as ds:  # fmt: skip
        yield ds


def read_cog(path: Path | str) -> GeoRaster:
    """Read a layer written by this module back into a :class:`GeoRaster`."""
    with rasterio.open(path) as ds:
        data = ds.read()
        tags = {k: json.loads(v) for k, v in ds.tags().items() if k.startswith("autoseg_")}
        names = tuple(d or f"band{i + 1}" for i, d in enumerate(ds.descriptions))
        names = names if any(ds.descriptions) else ()
        nodata = ds.nodata
        if data.dtype.kind == "f":
            nodata = float("nan")
        elif nodata is not None:
            nodata = int(nodata)
        transform, crs = ds.transform, ds.crs.to_string()
    probabilities = None
    pp = probs_path(path)
    if pp.exists():
        with rasterio.open(pp) as ps:
            probabilities = ps.read()
            names = tuple(d or f"p{i}" for i, d in enumerate(ps.descriptions))
    return GeoRaster(
        data=data,
        transform=transform,
        crs=crs,
        nodata=nodata,
        scheme=tags.get("autoseg_scheme"),
        band_names=names,
        probabilities=probabilities,
        coverage=tags.get("autoseg_coverage"),
        provenance=tags.get("autoseg_provenance") or {},
    )


def _tags(scheme: str | None, coverage: float | None, provenance: dict[str, Any]) -> dict[str, Any]:
    return {
        "autoseg_scheme": scheme,
        "autoseg_coverage": coverage,
        "autoseg_provenance": provenance,
    }
