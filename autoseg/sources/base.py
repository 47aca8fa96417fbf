"""The raster-source protocol: "give me this layer over this area, at this resolution, in this CRS".

Every provider (``local`` GeoTIFF / COG, ``planetary-computer`` STAC, ``earth-engine``) implements
:class:`RasterSource`. A :class:`LayerRequest` says what is wanted; the answer is a
:class:`GeoRaster` on exactly the requested grid (``crs``, ``bounds``, ``resolution``), with
nodata kept as nodata (``nodata`` value for integer layers, NaN for float layers), never turned
into a class.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import date
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from affine import Affine

LayerKind = Literal["landcover", "elevation", "imagery"]


@dataclass(frozen=True)
class GridSpec:
    """A north-up raster grid: CRS (EPSG code or WKT), bounds and pixel size in CRS units."""

    crs: str
    bounds: tuple[float, float, float, float]  # (xmin, ymin, xmax, ymax)
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the grid."""
        xmin, ymin, xmax, ymax = self.bounds
        return (
            max(1, int(round((ymax - ymin) / self.resolution))),
            max(1, int(round((xmax - xmin) / self.resolution))),
        )

    @property
    def transform(self) -> Affine:
        """Affine transform of the grid (pixel corner convention, as rasterio)."""
        xmin, _, _, ymax = self.bounds
        return Affine(self.resolution, 0.0, xmin, 0.0, -self.resolution, ymax)


@dataclass(frozen=True)
class LayerRequest:
    """One layer wanted over one grid, optionally within a date window."""

    kind: LayerKind
    grid: GridSpec
    date_window: tuple[date, date] | None = None
    options: dict = field(default_factory=dict)


@dataclass
class GeoRaster:
    """A raster on a grid: ``data`` is ``(bands, rows, cols)``.

    Land cover: ``data`` is uint8 ``(1, rows, cols)`` class ids of ``scheme`` (nodata 255) and
    ``probabilities`` optionally float32 ``(C, rows, cols)`` per-class probabilities (Dynamic
    World's 9 bands, in the scheme's id order), ``band_names`` naming them. Elevation: float32
    metres, NaN = nodata. Imagery: float32 bands.
    """

    data: np.ndarray
    transform: Affine
    crs: str
    nodata: float | int | None
    scheme: str | None = None
    band_names: tuple[str, ...] = ()
    probabilities: np.ndarray | None = None
    #: fraction of the grid's pixels with data (``None``: not measured); set by remote providers
    coverage: float | None = None
    #: where the pixels came from (provider, collection, item ids, dates...), JSON-serialisable
    provenance: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self.data.shape[-2:]  # type: ignore[return-value]

    @property
    def resolution(self) -> float:
        """Pixel size in CRS units (north-up grids)."""
        return float(self.transform.a)


@runtime_checkable
class RasterSource(Protocol):
    """A provider of raster layers."""

    name: str

    def read(self, request: LayerRequest) -> GeoRaster:
        """Return the requested layer on exactly ``request.grid``."""
        ...

    def cache_key(self, request: LayerRequest) -> str:
        """A stable string identifying the request's result (for on-disk caching)."""
        ...
