"""The ``local`` provider: GeoTIFF / COG files or URLs, reprojected onto the requested grid.

Also home of :func:`reproject_to_grid`, the one place where autoseg warps a raster onto a
:class:`~autoseg.sources.base.GridSpec` (nearest for land cover, cubic for elevation and
bilinear for imagery; see docs/conventions.md). Other providers reuse it.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import rasterio
from rasterio.enums import ColorInterp, Resampling
from rasterio.errors import RasterioIOError
from rasterio.vrt import WarpedVRT

from autoseg.errors import AutosegError
from autoseg.sources.base import GeoRaster, GridSpec, LayerKind, LayerRequest

LANDCOVER_NODATA = 255

RESAMPLING: dict[LayerKind, Resampling] = {
    "landcover": Resampling.nearest,
    "elevation": Resampling.cubic,
    "imagery": Resampling.bilinear,
}


class RasterReadError(AutosegError, ValueError):
    """A raster could not be read; the message names the file and what to do."""


def reproject_to_grid(
    dataset: rasterio.io.DatasetReader,
    grid: GridSpec,
    kind: LayerKind,
    *,
    bands: list[int] | None = None,
    resampling: Resampling | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Warp ``dataset`` onto ``grid`` and return ``(data, valid)``.

    ``data`` is ``(bands, rows, cols)``: uint8 for land cover (nodata 255), float32 otherwise
    (NaN where there is no data). ``valid`` is a boolean ``(rows, cols)`` coverage mask. Only the
    the source pixels the grid needs are read (a :class:`~rasterio.vrt.WarpedVRT`).
    """
    rows, cols = grid.shape
    bands = bands or list(range(1, dataset.count + 1))
    resampling = resampling if resampling is not None else RESAMPLING[kind]
    src_nodata = dataset.nodata
    # without nodata, coverage comes from an alpha band: the file's own if it has one (a 4-band
    # uint8 GeoTIFF written as RGBA), else one the warper adds
    has_alpha = ColorInterp.alpha in dataset.colorinterp
    with WarpedVRT(
        dataset,
        crs=grid.crs,
        transform=grid.transform,
        width=cols,
        height=rows,
        resampling=resampling,
        src_nodata=src_nodata,
        nodata=src_nodata,
        add_alpha=src_nodata is None and not has_alpha,
    ) as vrt:
        data = vrt.read(bands)
        if src_nodata is None and not has_alpha:
            valid = vrt.read(vrt.count) > 0  # the alpha band the warper added
        else:
            valid = vrt.read_masks(1) > 0
    if kind == "landcover":
        out = data.astype(np.uint8)
        out[:, ~valid] = LANDCOVER_NODATA
        if src_nodata is not None:
            out[data == src_nodata] = LANDCOVER_NODATA
    else:
        out = data.astype(np.float32)
        out[:, ~valid] = np.nan
        if src_nodata is not None and not np.isnan(src_nodata):
            out[data == src_nodata] = np.nan
    return out, valid


class LocalSource:
    """Rasters from a local path or a URL GDAL can open (``/vsicurl/``, ``https://``)."""

    name = "local"

    def __init__(
        self, path: str | Path, *, scheme: str | None = None, bands: list[int] | None = None
    ):
        """Open nothing yet; ``path`` is checked when read."""
        self.path = str(path)
        self.scheme = scheme
        self.bands = bands

    def _open(self) -> rasterio.io.DatasetReader:
        if "://" not in self.path and not Path(self.path).exists():
            raise RasterReadError(
                f"raster {self.path} does not exist; fix the path in campaign.yaml "
                "(paths are relative to the campaign folder)"
            )
        try:
            return rasterio.open(self.path)
        except RasterioIOError as exc:
            raise RasterReadError(
                f"raster {self.path} cannot be read ({exc}); it must be a GeoTIFF/COG "
                "with a CRS and a geotransform"
            ) from exc

    def read(self, request: LayerRequest) -> GeoRaster:
        """Read the layer onto ``request.grid`` (see :func:`reproject_to_grid`).

        Multi-band land cover (Dynamic World's layout: 9 probability bands plus ``label``) is
        recognised by band descriptions: the ``label`` band is warped with nearest resampling,
        the probability bands bilinearly into ``probabilities``.
        """
        with self._open() as ds:
            if ds.crs is None:
                raise RasterReadError(
                    f"raster {self.path} has no CRS; assign one (e.g. `gdal_edit.py -a_srs "
                    "EPSG:32616 FILE`) or export it again with georeferencing"
                )
            bands = self.bands or request.options.get("bands")
            names = tuple(d or f"band{i + 1}" for i, d in enumerate(ds.descriptions))
            probabilities = None
            prob_names: tuple[str, ...] = ()
            if request.kind == "landcover" and not bands and ds.count > 1:
                if "label" not in names:
                    raise RasterReadError(
                        f"land cover {self.path} has {ds.count} bands but none is described as "
                        "'label'; name the class band 'label' (Dynamic World layout: 9 probability "
                        "bands + label) or give `bands: [N]` for the band holding class ids"
                    )
                label_band = names.index("label") + 1
                prob_bands = [b for b in range(1, ds.count + 1) if b != label_band]
                data, _ = reproject_to_grid(ds, request.grid, "landcover", bands=[label_band])
                probabilities, _ = reproject_to_grid(ds, request.grid, "imagery", bands=prob_bands)
                prob_names = tuple(names[b - 1] for b in prob_bands)
            else:
                data, _ = reproject_to_grid(ds, request.grid, request.kind, bands=bands)
                if request.kind == "landcover" and data.shape[0] != 1:
                    raise RasterReadError(f"land cover {self.path}: give exactly one class band")
        return GeoRaster(
            data=data,
            transform=request.grid.transform,
            crs=request.grid.crs,
            nodata=LANDCOVER_NODATA if request.kind == "landcover" else np.nan,
            scheme=self.scheme,
            band_names=prob_names,
            probabilities=probabilities,
            provenance={"provider": "local", "path": str(self.path)},
        )

    def cache_key(self, request: LayerRequest) -> str:
        """Hash of the file identity (path, size, mtime) and the grid."""
        p = Path(self.path)
        stat = f"{p.stat().st_size}:{p.stat().st_mtime_ns}" if p.exists() else ""
        text = f"local|{self.path}|{stat}|{request.kind}|{request.grid}|{self.bands}"
        return hashlib.sha256(text.encode()).hexdigest()[:24]
