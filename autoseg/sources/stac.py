"""The ``planetary-computer`` provider: a STAC API search, signed assets, odc-stac onto the grid.

One read is:

1. **search** (pystac-client) the collection over the grid's bounds in WGS84 (densified edges) and
   the date window (items whose time range intersects it), optionally ``gsd``-filtered
   (``3dep-seamless`` holds 10 m and 30 m tiles);
2. **sign** each asset href just before GDAL opens it (odc-stac's ``patch_url``), with a SAS token
   from the token endpoint (Planetary Computer's ``/api/sas/v1/token/{account}/{container}``),
   cached until a minute before it expires, as ``planetary_computer.sign`` does;
3. **load lazily** with odc-stac onto exactly the requested :class:`~autoseg.sources.base.GridSpec`
   (Dask chunks; each item is warped from its own CRS, so tiles across a UTM zone boundary
   mosaic correctly; nearest for land cover, cubic for elevation, bilinear for imagery);
   the newest item wins where items overlap, nodata stays nodata;
4. **compute window by window**, each window under the retry layer, straight into the on-disk
   COG cache (or into memory when no cache is given), counting the pixels with data.

Land cover comes back as uint8 ids of the product's class scheme with nodata 255; elevation as
float32 metres with NaN; imagery as float32 bands with NaN.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, date, datetime
from urllib.parse import urlparse

import numpy as np

from autoseg.sources.base import GeoRaster, GridSpec, LayerKind, LayerRequest
from autoseg.sources.cache import CacheKey, RasterCache
from autoseg.sources.retry import (
    NoCoverageError,
    PermanentAcquisitionError,
    RetryPolicy,
    Where,
    call_with_retry,
)

log = logging.getLogger(__name__)

PC_STAC_URL = "https://planetarycomputer.microsoft.com/api/stac/v1"
PC_SAS_URL = "https://planetarycomputer.microsoft.com/api/sas/v1/token"
BLOB_DOMAIN = ".blob.core.windows.net"
LANDCOVER_NODATA = 255

RESAMPLING: dict[str, str] = {"landcover": "nearest", "elevation": "cubic", "imagery": "bilinear"}


@dataclass(frozen=True)
class CollectionInfo:
    """How autoseg reads one Planetary Computer collection."""

    kind: LayerKind
    asset: str
    scheme: str | None = None
    nodata: float | int | None = None
    gsd: tuple[float, ...] = ()
    bands: tuple[str, ...] = ()


#: Collections and assets as Planetary Computer names them.
COLLECTIONS: dict[str, CollectionInfo] = {
    "io-lulc-annual-v02": CollectionInfo("landcover", "data", "io-lulc", 0),
    "esa-worldcover": CollectionInfo("landcover", "map", "esa-worldcover", 0),
    "chesapeake-lc-7": CollectionInfo("landcover", "data", "chesapeake-7", 0),
    "3dep-seamless": CollectionInfo("elevation", "data", None, None, gsd=(10.0, 30.0)),
    "3dep-lidar-dsm": CollectionInfo("elevation", "data", None, None),
    "3dep-lidar-dtm": CollectionInfo("elevation", "data", None, None),
    "naip": CollectionInfo("imagery", "image", None, 0, bands=("red", "green", "blue", "nir")),
}


def clear_gdal_http_cache() -> bool:
    """Drop GDAL's ``/vsicurl/`` cache (it remembers failed responses); ``False`` if GDAL not found.

    Called before a window is retried: without it GDAL answers the retry from its cache with the
    same 503, and no new request is made.
    """
    import ctypes
    import ctypes.util
    import glob

    global _GDAL
    if _GDAL is None:
        import rasterio

        found = glob.glob(
            os.path.join(os.path.dirname(rasterio.__path__[0]), "rasterio.libs", "libgdal*")
        )
        path = found[0] if found else ctypes.util.find_library("gdal")
        if not path:
            return False
        _GDAL = ctypes.CDLL(path)
    _GDAL.VSICurlClearCache()
    return True


_GDAL = None


def wgs84_bbox(grid: GridSpec) -> tuple[float, float, float, float]:
    """The grid's bounds in WGS84 lon/lat, edges densified (what a STAC search wants)."""
    from rasterio.warp import transform_bounds

    return tuple(transform_bounds(grid.crs, "EPSG:4326", *grid.bounds, densify_pts=21))  # type: ignore[return-value]


class SasSigner:
    """Signs asset hrefs with SAS tokens from a Planetary Computer-style token endpoint.

    Args:
        sas_url: the token endpoint (default ``$PC_SDK_SAS_URL``, else Planetary Computer's).
        mode: ``"auto"`` signs Azure Blob hrefs (``*.blob.core.windows.net``) like
            ``planetary_computer.sign``; ``"all"`` also path-style hrefs
            ``http(s)://host/<account>/<container>/...`` (Azurite, a private mirror);
            ``"none"`` signs nothing.
        policy: retry policy of the token request.
        timeout_s: timeout of one token request.
    """

    def __init__(
        self,
        sas_url: str | None = None,
        mode: str = "auto",
        policy: RetryPolicy | None = None,
        timeout_s: float = 15.0,
    ):
        self.sas_url = (sas_url or os.environ.get("PC_SDK_SAS_URL") or PC_SAS_URL).rstrip("/")
        self.mode = mode
        self.policy = policy or RetryPolicy()
        self.timeout_s = timeout_s
        self._tokens: dict[tuple[str, str], object] = {}
        self._lock = threading.Lock()
        self.requests_made = 0

    def _account_container(self, href: str) -> tuple[str, str] | None:
        u = urlparse(href)
        if u.scheme not in ("http", "https"):
            return None
        if "st=" in u.query and "sig=" in u.query:
            return None  # already signed
        parts = u.path.lstrip("/").split("/")
        if u.netloc.endswith(BLOB_DOMAIN):
            if u.netloc == "ai4edatasetspublicassets" + BLOB_DOMAIN or len(parts) < 2:
                return None
            return u.netloc.split(".")[0], parts[0]
        if self.mode == "all" and len(parts) >= 3:
            return parts[0], parts[1]
        return None

    def _token(self, account: str, container: str):
        from planetary_computer.sas import SASToken

        with self._lock:
            tok = self._tokens.get((account, container))
            if tok is not None and tok.ttl() >= 60:  # type: ignore[attr-defined]
                return tok
        import requests

        url = f"{self.sas_url}/{account}/{container}"
        key = os.environ.get("PC_SDK_SUBSCRIPTION_KEY")
        headers = {"Ocp-Apim-Subscription-Key": key} if key else None

        def fetch():
            self.requests_made += 1
            r = requests.get(url, headers=headers, timeout=self.timeout_s)
            r.raise_for_status()
            return SASToken(**r.json())

        where = Where(
            "planetary-computer", f"SAS token for {account}/{container}", url=self.sas_url
        )
        tok = call_with_retry(fetch, where, self.policy, what="SAS token request")
        with self._lock:
            self._tokens[(account, container)] = tok
        return tok

    def __call__(self, href: str) -> str:
        """The signed href (unchanged when it needs no signature)."""
        if self.mode == "none":
            return href
        ac = self._account_container(href)
        if ac is None:
            return href
        return self._token(*ac).sign(href).href  # type: ignore[attr-defined]


def _item_sort_key(item) -> str:
    p = item.properties
    return str(p.get("end_datetime") or p.get("datetime") or p.get("start_datetime") or "")


class PlanetaryComputerSource:
    """Layers from a STAC API shaped like Planetary Computer's (by default the public one).

    Args:
        collection: STAC collection id (``io-lulc-annual-v02``, ``esa-worldcover``,
            ``chesapeake-lc-7``, ``3dep-seamless``, ``3dep-lidar-dsm``, ``3dep-lidar-dtm``, ``naip``
            or any other, then with ``asset`` and ``kind`` given).
        asset: asset key (default from :data:`COLLECTIONS`).
        url: STAC API root.
        scheme: class scheme of land cover ids (default from :data:`COLLECTIONS`).
        gsd: keep items whose ``gsd`` property equals this (``3dep-seamless``: 10 or 30; default
            10 when the grid is finer than 30 m, else 30).
        nodata: the product's nodata value (default: the item's ``raster:bands``, else the table).
        dates: date window used when the request has none.
        sign: signing mode of :class:`SasSigner`; sas_url: its endpoint.
        chunk: window size in pixels computed at a time.
        concurrency: windows computed at once.
        min_coverage: fail (:class:`NoCoverageError`) below this fraction of the grid with data.
        retry: retry policy of every request; timeout_s: timeout of one HTTP request.
        cache: where acquired layers are kept (``None``: no cache).
        max_items: most items a search may return.
    """

    name = "planetary-computer"

    def __init__(
        self,
        collection: str,
        *,
        asset: str | None = None,
        url: str = PC_STAC_URL,
        kind: LayerKind | None = None,
        scheme: str | None = None,
        gsd: float | None = None,
        nodata: float | int | None = None,
        dates: tuple[date, date] | None = None,
        sign: str = "auto",
        sas_url: str | None = None,
        chunk: int = 1024,
        concurrency: int = 4,
        min_coverage: float = 0.0,
        retry: RetryPolicy | None = None,
        timeout_s: float = 30.0,
        cache: RasterCache | None = None,
        max_items: int = 500,
    ):
        info = COLLECTIONS.get(collection)
        if info is None and (asset is None or kind is None):
            raise ValueError(
                f"collection {collection!r} is not one autoseg knows ({sorted(COLLECTIONS)}); "
                "give `asset` and `kind` (landcover | elevation | imagery) for it"
            )
        self.collection = collection
        self.info = info or CollectionInfo(kind or "imagery", asset or "data")
        self.asset = asset or self.info.asset
        self.kind: LayerKind = kind or self.info.kind
        self.url = url.rstrip("/")
        self.scheme = scheme or self.info.scheme
        self.gsd = gsd
        self.nodata = nodata
        self.dates = dates
        self.retry = retry or RetryPolicy(timeout_s=timeout_s)
        self.timeout_s = timeout_s
        self.signer = SasSigner(sas_url, sign, self.retry, timeout_s)
        self.chunk = int(chunk)
        self.concurrency = max(1, int(concurrency))
        self.min_coverage = float(min_coverage)
        self.cache = cache
        self.max_items = max_items
        self.last_items: list[str] = []

    # -- request bookkeeping
    def _dates(self, request: LayerRequest) -> tuple[date, date] | None:
        return request.date_window or self.dates

    def _gsd(self, request: LayerRequest) -> float | None:
        gsd = request.options.get("gsd", self.gsd)
        if gsd is None and self.info.gsd:
            gsd = (
                min(self.info.gsd)
                if request.grid.resolution < max(self.info.gsd)
                else max(self.info.gsd)
            )
        return float(gsd) if gsd is not None else None

    def _where(self, request: LayerRequest) -> Where:
        d = self._dates(request)
        return Where(
            self.name,
            self.collection,
            tuple(round(v, 6) for v in wgs84_bbox(request.grid)),
            "WGS84 lon/lat",
            (d[0].isoformat(), d[1].isoformat()) if d else None,
            self.url,
        )

    def cache_parts(self, request: LayerRequest) -> CacheKey:
        """The full cache key of ``request``."""
        return CacheKey.for_request(
            self.name,
            self.collection,
            self.asset,
            request,
            self._dates(request),
            url=self.url,
            gsd=self._gsd(request),
            kind=request.kind,
            bands=request.options.get("bands"),
            scheme=self.scheme,
        )

    def cache_key(self, request: LayerRequest) -> str:
        """A stable string identifying the request's result."""
        return str(self.cache_parts(request))

    # -- 1. search
    def search(self, request: LayerRequest) -> list:
        """STAC items over the request's area and dates, newest first."""
        from pystac_client import Client
        from pystac_client.stac_api_io import StacApiIO

        where = self._where(request)
        dates = self._dates(request)
        gsd = self._gsd(request)

        def run() -> list:
            io = StacApiIO(timeout=self.timeout_s, max_retries=0)
            client = Client.open(self.url, stac_io=io)
            kw: dict = {}
            if dates:
                kw["datetime"] = (
                    f"{dates[0].isoformat()}T00:00:00Z/{dates[1].isoformat()}T23:59:59Z"
                )
            if gsd is not None:
                kw["query"] = {"gsd": {"eq": gsd}}
            s = client.search(
                collections=[self.collection],
                bbox=where.bbox,
                max_items=self.max_items,
                limit=min(100, self.max_items),
                **kw,
            )
            return list(s.items())

        items = call_with_retry(run, where, self.retry, what="STAC search")
        if not items:
            raise NoCoverageError(
                f"no items for {where}"
                + (f" with gsd {gsd:g}" if gsd is not None else "")
                + ": widen the date window (`dates:`), check the collection name, or use another "
                "provider for this area",
                0.0,
            )
        missing = [it.id for it in items if self.asset not in it.assets]
        if missing:
            raise PermanentAcquisitionError(
                f"items {missing[:5]} of {where} have no asset {self.asset!r} "
                f"(they have {sorted(items[0].assets)}): set `asset:` to one of those"
            )
        items.sort(key=_item_sort_key, reverse=True)
        return items

    # -- 2./3. lazy load
    def _src_nodata(self, items) -> float | int | None:
        if self.nodata is not None:
            return self.nodata
        bands = items[0].assets[self.asset].extra_fields.get("raster:bands") or []
        if bands and bands[0].get("nodata") is not None:
            return bands[0]["nodata"]
        return self.info.nodata

    def lazy(self, request: LayerRequest, items: list):
        """A Dask-backed ``(bands, rows, cols)`` DataArray of the items on ``request.grid``."""
        import odc.stac
        from odc.geo.geobox import GeoBox

        grid = request.grid
        rows, cols = grid.shape
        gbox = GeoBox((rows, cols), grid.transform, grid.crs)
        src_nodata = self._src_nodata(items)
        # a multi-band asset (NAIP's `image`: R, G, B, NIR) is addressed band by band in odc-stac,
        # which then takes each band's nodata from the item's raster:bands
        n_bands = len(items[0].assets[self.asset].extra_fields.get("raster:bands") or [None])
        names = (
            [self.asset] if n_bands == 1 else [f"{self.asset}.{i}" for i in range(1, n_bands + 1)]
        )
        cfg = (
            {self.collection: {"assets": {self.asset: {"nodata": src_nodata}}}}
            if src_nodata is not None and n_bands == 1
            else {}
        )
        odc.stac.configure_rio(
            cloud_defaults=True,
            GDAL_HTTP_MAX_RETRY="0",
            GDAL_HTTP_TIMEOUT=str(int(self.timeout_s)),
            GDAL_HTTP_CONNECTTIMEOUT=str(int(min(self.timeout_s, 10))),
        )
        ds = odc.stac.load(
            items,
            bands=names,
            geobox=gbox,
            groupby=lambda *_: "mosaic",
            resampling=request.options.get("resampling", RESAMPLING[request.kind]),
            chunks={"x": self.chunk, "y": self.chunk},
            patch_url=self.signer,
            stac_cfg=cfg,
            preserve_original_order=True,
            fail_on_error=True,
        )
        names = [v for v in ds.data_vars]
        arrays = [ds[v].isel(time=0) for v in names]
        import xarray as xr

        da = xr.concat(arrays, dim="band") if len(arrays) > 1 else arrays[0].expand_dims("band")
        da.attrs["src_nodata"] = src_nodata
        return da

    # -- 4. compute
    def read(self, request: LayerRequest) -> GeoRaster:
        """The layer on exactly ``request.grid`` (from the cache when there)."""
        if request.kind != self.kind:
            raise ValueError(
                f"collection {self.collection!r} holds {self.kind} layers, but the campaign asks "
                f"for {request.kind!r} from it; pick a {request.kind} collection "
                f"({[c for c, i in COLLECTIONS.items() if i.kind == request.kind]})"
            )
        key = self.cache_parts(request)
        if self.cache is not None:
            hit = self.cache.get(key)
            if hit is not None:
                log.info("cache hit %s", key)
                return hit
        items = self.search(request)
        self.last_items = [it.id for it in items]
        da = self.lazy(request, items)
        where = self._where(request)
        out_dtype = np.uint8 if request.kind == "landcover" else np.float32
        out_nodata = LANDCOVER_NODATA if request.kind == "landcover" else float("nan")
        nb = da.shape[0]
        provenance = {
            "provider": self.name,
            "collection": self.collection,
            "asset": self.asset,
            "url": self.url,
            "items": self.last_items[:200],
            "dates": list(where.dates or []),
            "acquired": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        band_names = (
            tuple(self.info.bands)
            if request.kind == "imagery" and len(self.info.bands) == nb
            else ()
        )
        if self.cache is not None:
            with self.cache.writer(
                key,
                request.grid,
                nb,
                out_dtype,
                out_nodata,
                band_names,
                self.scheme if request.kind == "landcover" else None,
            ) as w:
                coverage = self._compute(da, request, where, w.write)
                self._check_coverage(coverage, where)
                w.coverage, w.provenance = coverage, provenance
            return self.cache.get(key)  # type: ignore[return-value]
        rows, cols = request.grid.shape
        buf = np.empty((nb, rows, cols), out_dtype)

        def put(block: np.ndarray, r: int, c: int) -> None:
            buf[:, r : r + block.shape[1], c : c + block.shape[2]] = block

        coverage = self._compute(da, request, where, put)
        self._check_coverage(coverage, where)
        return GeoRaster(
            data=buf,
            transform=request.grid.transform,
            crs=request.grid.crs,
            nodata=out_nodata,
            scheme=self.scheme if request.kind == "landcover" else None,
            band_names=band_names,
            coverage=coverage,
            provenance=provenance,
        )

    def _check_coverage(self, coverage: float, where: Where) -> None:
        if coverage == 0.0 or coverage < self.min_coverage:
            raise NoCoverageError(
                f"{where}: items found ({len(self.last_items)}) but they cover only "
                f"{100 * coverage:.1f}% of the area (min_coverage {100 * self.min_coverage:.0f}%)",
                coverage,
            )
        if coverage < 1.0:
            log.warning("%s covers %.1f%% of the area; the rest is nodata", where, 100 * coverage)

    def _compute(
        self, da, request: LayerRequest, where: Where, put: Callable[[np.ndarray, int, int], None]
    ) -> float:
        src_nodata = da.attrs.get("src_nodata")
        arr = da.data  # dask (bands, rows, cols)
        row_edges = np.concatenate([[0], np.cumsum(arr.chunks[1])])
        col_edges = np.concatenate([[0], np.cumsum(arr.chunks[2])])
        n_blocks = (len(row_edges) - 1) * (len(col_edges) - 1)
        kind = request.kind

        def one(i: int, j: int) -> tuple[np.ndarray, int, int, int]:
            block = arr.blocks[:, i, j]
            raw = call_with_retry(
                lambda: np.asarray(block.compute(scheduler="synchronous")),
                where,
                self.retry,
                what=f"read window {i},{j} of {n_blocks}",
                on_retry=lambda *_: clear_gdal_http_cache(),
            )
            if kind == "landcover":
                valid = (
                    np.ones(raw.shape[1:], bool) if src_nodata is None else (raw[0] != src_nodata)
                )
                out = raw.astype(np.uint8)
                out[:, ~valid] = LANDCOVER_NODATA
            else:
                out = raw.astype(np.float32)
                if src_nodata is not None and not (
                    isinstance(src_nodata, float) and np.isnan(src_nodata)
                ):
                    out[raw == src_nodata] = np.nan
                valid = ~np.isnan(out).all(axis=0)
            return out, int(row_edges[i]), int(col_edges[j]), int(valid.sum())

        n_valid = 0
        jobs = [(i, j) for i in range(len(row_edges) - 1) for j in range(len(col_edges) - 1)]
        with ThreadPoolExecutor(self.concurrency) as pool:
            for out, r, c, nv in pool.map(lambda ij: one(*ij), jobs):
                put(out, r, c)
                n_valid += nv
        rows, cols = request.grid.shape
        return n_valid / float(rows * cols)
