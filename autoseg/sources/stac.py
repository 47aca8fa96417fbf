"""The ``planetary-computer`` provider: a STAC API search, signed assets, odc-stac onto the grid.

One read is:

0. **check the collection** (``/collections/{id}``): it exists, it declares the asset; its
   ``item_assets`` / ``summaries`` give nodata and band counts the items may leave out;
1. **search** (pystac-client) the collection over the grid's bounds in WGS84 (densified edges),
   with a date filter only when one is configured (``dates:``), then filter by ``gsd`` on the
   client (``3dep-seamless`` holds 10 m and 30 m tiles; items state their size as ``gsd``,
   ``raster:bands`` ``spatial_resolution`` or ``proj:transform``) and apply the collection's
   **date rule** (:data:`DateRule`: elevation at any date, the finest then newest first; annual
   land cover: the product year nearest the flight; imagery: nearest the flight first); every
   item must name its CRS (or carry one in its file) and some item must cover the flight path;
2. **sign** each asset href just before GDAL opens it (odc-stac's ``patch_url``), with a SAS token
   from the token endpoint (Planetary Computer's ``/api/sas/v1/token/{account}/{container}``),
   cached until a minute before it expires, as ``planetary_computer.sign`` does;
3. **load lazily** with odc-stac onto exactly the requested :class:`~autoseg.sources.base.GridSpec`
   (Dask chunks; each item is warped from its own CRS, so tiles across a UTM zone boundary
   mosaic correctly; nearest for land cover, cubic for elevation, bilinear for imagery);
   the first item of the date rule's order wins where items overlap, nodata stays nodata;
   a multi-band asset is read band by band (``raster:bands``, else ``eo:bands``: NAIP);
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
from typing import Literal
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


#: How a collection's items are chosen in time (see docs/acquisition.md, "Dates"):
#:
#: - ``any``: no date filter; the finest resolution wins where items overlap, then the newest
#:   (elevation: a DEM is dated by its source survey, not by the flight);
#: - ``product-year``: the product year nearest the flight date (ties: the later year), only
#:   that year's items (annual land cover products);
#: - ``nearest``: items nearest the flight date win where they overlap (imagery).
#:
#: A configured ``dates: [start, end]`` (or a request's explicit window) is always honoured as a
#: search filter, and the rule then orders what it finds.
DateRule = Literal["any", "product-year", "nearest"]


@dataclass(frozen=True)
class CollectionInfo:
    """How autoseg reads one Planetary Computer collection.

    ``nodata`` is the fallback when neither the items nor the collection JSON declare one
    (``raster:bands``); it matches the published templates (see tests/data/stac).
    """

    kind: LayerKind
    asset: str
    scheme: str | None = None
    nodata: float | int | None = None
    gsd: tuple[float, ...] = ()
    bands: tuple[str, ...] = ()
    dates: DateRule = "nearest"


#: Collections and assets as Planetary Computer names them (checked against the published
#: collection templates vendored under tests/data/stac/).
COLLECTIONS: dict[str, CollectionInfo] = {
    "io-lulc-annual-v02": CollectionInfo("landcover", "data", "io-lulc", 0, dates="product-year"),
    "esa-worldcover": CollectionInfo("landcover", "map", "esa-worldcover", 0, dates="product-year"),
    "chesapeake-lc-7": CollectionInfo(
        "landcover", "data", "chesapeake-7", 15, dates="product-year"
    ),
    "chesapeake-lc-13": CollectionInfo(
        "landcover", "data", "chesapeake-13", 0, dates="product-year"
    ),
    "3dep-seamless": CollectionInfo("elevation", "data", gsd=(10.0, 30.0), dates="any"),
    "3dep-lidar-dsm": CollectionInfo("elevation", "data", gsd=(2.0,), dates="any"),
    "3dep-lidar-dtm": CollectionInfo("elevation", "data", gsd=(2.0,), dates="any"),
    "naip": CollectionInfo(
        "imagery", "image", None, 0, bands=("red", "green", "blue", "nir"), dates="nearest"
    ),
}

#: Item properties / asset fields that give an item's CRS (STAC projection extension 1.x / 2.x).
PROJ_KEYS = ("proj:epsg", "proj:code", "proj:wkt2", "proj:projjson")


def item_time(item) -> datetime | None:
    """The item's time: ``datetime``, else the middle of ``start_datetime``..``end_datetime``."""
    p = item.properties
    if p.get("datetime"):
        return _parse_time(p["datetime"])
    start, end = p.get("start_datetime"), p.get("end_datetime")
    if start and end:
        a, b = _parse_time(start), _parse_time(end)
        return a + (b - a) / 2
    return _parse_time(start or end) if (start or end) else None


def product_year(item) -> int | None:
    """The product year of an annual product's item: the year its time range starts."""
    p = item.properties
    t = _parse_time(p["start_datetime"]) if p.get("start_datetime") else item_time(item)
    return t.year if t is not None else None


def _parse_time(text: str) -> datetime:
    t = datetime.fromisoformat(str(text).replace("Z", "+00:00"))
    return t if t.tzinfo else t.replace(tzinfo=UTC)


def item_resolution_m(item, asset: str) -> float | None:
    """Pixel size of an item's asset in metres (``None`` when the metadata says nothing).

    ``gsd``, else ``raster:bands``' ``spatial_resolution``, else ``proj:transform`` (degrees
    taken as 111.32 km at the equator times the cosine of the item's latitude).
    """
    p = item.properties
    a = item.assets[asset].extra_fields if asset in item.assets else {}
    if p.get("gsd") is not None:
        return float(p["gsd"])
    if a.get("gsd") is not None:
        return float(a["gsd"])
    for bands in (a.get("raster:bands"), p.get("raster:bands")):
        if bands and bands[0].get("spatial_resolution") is not None:
            return float(bands[0]["spatial_resolution"])
    tr = a.get("proj:transform") or p.get("proj:transform")
    if tr:
        size = abs(float(tr[0]))
        epsg = a.get("proj:epsg") or p.get("proj:epsg")
        if size < 0.1 and epsg in (4326, 4269, 4258, 4617, 6318):  # degrees
            lat = 0.5 * (item.bbox[1] + item.bbox[3]) if item.bbox else 0.0
            return size * 111_320.0 * max(0.01, np.cos(np.radians(lat)))
        return size
    return None


def asset_band_count(fields: dict) -> int | None:
    """Bands an asset declares (``None`` when it does not say).

    ``raster:bands``, else ``eo:bands`` (NAIP's items carry only ``eo:bands``).
    """
    for key in ("raster:bands", "eo:bands"):
        if fields.get(key):
            return len(fields[key])
    return None


def has_crs_metadata(item, asset: str) -> bool:
    """Whether the item (or its asset) names its CRS with the projection extension."""
    a = item.assets[asset].extra_fields if asset in item.assets else {}
    return any(item.properties.get(k) or a.get(k) for k in PROJ_KEYS)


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


def _same_size(size: float | None, gsd: float, item) -> bool:
    """Whether an item's pixel size matches the wanted ``gsd`` (within 10 %)."""
    if size is None:
        log.warning("item %s states no resolution; kept for gsd %g", item.id, gsd)
        return True
    return abs(size - gsd) <= 0.1 * gsd


def _with_raster_bands(item, asset: str, n_bands: int, nodata):
    """A copy of ``item`` whose multi-band asset lists one ``raster:bands`` entry per band.

    odc-stac needs them to address the bands of an asset that declares only ``eo:bands``;
    nothing else changes.
    """
    fields = item.assets[asset].extra_fields
    if len(fields.get("raster:bands") or []) == n_bands:
        return item
    item = item.clone()
    band = {} if nodata is None else {"nodata": nodata}
    item.assets[asset].extra_fields["raster:bands"] = [dict(band) for _ in range(n_bands)]
    return item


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
        nodata: the product's nodata value (default: the item's ``raster:bands``, else the
            collection's ``item_assets`` / ``summaries``, else the table).
        dates: ``[start, end]`` search filter, always honoured (a request's explicit window
            wins over it); without it the collection's date rule alone chooses items.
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
        #: fraction of the flight path the last search's items cover (``None``: not checked)
        self.path_coverage: float | None = None
        self._collection: dict | None = None

    # -- request bookkeeping
    def _dates(self, request: LayerRequest) -> tuple[date, date] | None:
        """The search's date filter.

        The request's explicit window, else the configured ``dates:``; ``None``: no filter,
        the collection's date rule alone chooses.
        """
        return request.date_window or self.dates

    def date_rule(self, request: LayerRequest) -> str:
        """The collection's date rule for this request, in words (error messages, run record)."""
        fd = request.flight_date
        rule = self.info.dates
        if rule == "any":
            return "any date (no date filter), the finest then the newest item wins"
        if rule == "product-year":
            return f"the product year nearest {fd}" if fd else "the newest product year"
        return f"items nearest {fd} win" if fd else "the newest items win"

    def _flight_key(self, request: LayerRequest) -> str | None:
        fd = request.flight_date
        if self.info.dates == "any" or fd is None:
            return None
        return str(fd.year) if self.info.dates == "product-year" else fd.isoformat()

    def _gsd(self, request: LayerRequest) -> float | None:
        gsd = request.options.get("gsd", self.gsd)
        if gsd is None and len(self.info.gsd) > 1:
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
            asset=self.asset,
            date_rule=None if d else self.date_rule(request),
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
            date_rule=self.info.dates,
            flight=self._flight_key(request),
        )

    def cache_key(self, request: LayerRequest) -> str:
        """A stable string identifying the request's result."""
        return str(self.cache_parts(request))

    # -- 0. the collection
    def collection_json(self) -> dict:
        """The collection's JSON from the API (fetched once per source).

        A missing collection is a :class:`PermanentAcquisitionError` naming the collections
        the API has.
        """
        if self._collection is not None:
            return self._collection
        import requests

        url = f"{self.url}/collections/{self.collection}"
        where = Where(self.name, self.collection, url=self.url, asset=self.asset)

        def fetch() -> dict:
            r = requests.get(url, timeout=self.timeout_s)
            if r.status_code == 404:
                have = requests.get(f"{self.url}/collections", timeout=self.timeout_s)
                if have.status_code != 200:
                    raise PermanentAcquisitionError(
                        f"{where}: no STAC API at {self.url} (HTTP 404 for the collection, "
                        f"HTTP {have.status_code} for /collections): check `url:`"
                    )
                ids = sorted(c["id"] for c in have.json().get("collections", []))
                raise PermanentAcquisitionError(
                    f"{where}: the API has no collection {self.collection!r} (HTTP 404); it has "
                    f"{ids[:40]}{' ...' if len(ids) > 40 else ''}: fix `collection:`"
                )
            r.raise_for_status()
            return r.json()

        self._collection = call_with_retry(fetch, where, self.retry, what="collection request")
        return self._collection

    def _collection_asset(self) -> dict:
        """The collection's ``item_assets`` entry of our asset (``{}`` when not declared)."""
        return (self.collection_json().get("item_assets") or {}).get(self.asset) or {}

    # -- 1. search
    def search(self, request: LayerRequest) -> list:
        """STAC items over the request's area, filtered and ordered by the date rule.

        The first item wins where items overlap (the mosaic order of :meth:`lazy`).

        Raises:
            PermanentAcquisitionError: the collection or the asset does not exist, or an
                item has no CRS.
            NoCoverageError: no item over the area (and dates, gsd), or none covers the flight.
        """
        from pystac_client import Client
        from pystac_client.stac_api_io import StacApiIO

        where = self._where(request)
        dates = self._dates(request)
        gsd = self._gsd(request)
        coll = self.collection_json()
        declared = coll.get("item_assets") or {}
        if declared and self.asset not in declared:
            raise PermanentAcquisitionError(
                f"{where}: the collection has no asset {self.asset!r} (its items have "
                f"{sorted(declared)}): set `asset:` to one of those"
            )

        def run() -> list:
            io = StacApiIO(timeout=self.timeout_s, max_retries=0)
            client = Client.open(self.url, stac_io=io)
            kw: dict = {}
            if dates:
                kw["datetime"] = (
                    f"{dates[0].isoformat()}T00:00:00Z/{dates[1].isoformat()}T23:59:59Z"
                )
            s = client.search(
                collections=[self.collection],
                bbox=where.bbox,
                max_items=self.max_items,
                limit=min(100, self.max_items),
                **kw,
            )
            return list(s.items())

        found = call_with_retry(run, where, self.retry, what="STAC search")
        items = found
        if gsd is not None:  # client-side: not every item carries a `gsd` property
            items = [it for it in found if _same_size(item_resolution_m(it, self.asset), gsd, it)]
        if not items:
            extent = coll.get("extent") or {}
            interval = ((extent.get("temporal") or {}).get("interval") or [[None, None]])[0]
            hint = (
                "widen `dates:` or drop it"
                if dates
                else "check that the collection covers this area (its extent: "
                f"{((extent.get('spatial') or {}).get('bbox') or [None])[0]}, "
                f"{interval[0]}..{interval[1]}) or use another provider"
            )
            raise NoCoverageError(
                f"no items for {where}"
                + (f" with gsd {gsd:g} (found {len(found)} at other gsd)" if gsd else "")
                + f": {hint}",
                0.0,
            )
        missing = [it.id for it in items if self.asset not in it.assets]
        if missing:
            raise PermanentAcquisitionError(
                f"items {missing[:5]} of {where} have no asset {self.asset!r} "
                f"(they have {sorted(items[0].assets)}): set `asset:` to one of those"
            )
        items = self._order(items, request)
        self._check_crs(items, where)
        self._check_path(items, request, where)
        return items

    def _order(self, items: list, request: LayerRequest) -> list:
        """Items filtered / ordered by the collection's date rule (first wins on overlaps)."""
        fd = request.flight_date
        flight = datetime(fd.year, fd.month, fd.day, 12, tzinfo=UTC) if fd else None
        far = datetime(1, 1, 1, tzinfo=UTC)

        def newest(it) -> float:
            return -(item_time(it) or far).timestamp()

        rule = self.info.dates
        if rule == "any":
            return sorted(
                items, key=lambda it: (item_resolution_m(it, self.asset) or 1e9, newest(it))
            )
        if rule == "product-year":
            years = {product_year(it) for it in items} - {None}
            if years:
                target = fd.year if fd else max(years)
                year = min(years, key=lambda y: (abs(y - target), -y))
                items = [it for it in items if product_year(it) == year]
            return sorted(items, key=newest)
        if flight is None:
            return sorted(items, key=newest)
        return sorted(
            items,
            key=lambda it: (abs(((item_time(it) or far) - flight).total_seconds()), newest(it)),
        )

    def _check_crs(self, items: list, where: Where) -> None:
        """Items without projection metadata must have a CRS in their file, else fail now."""
        import rasterio

        for it in items:
            if has_crs_metadata(it, self.asset):
                continue
            href = self.signer(it.assets[self.asset].href)

            def read_crs(href: str = href):
                # no sidecar probing (.aux.xml, .tfw...): one header read, as odc-stac reads
                with rasterio.Env(
                    GDAL_DISABLE_READDIR_ON_OPEN="EMPTY_DIR",
                    GDAL_HTTP_MAX_RETRY="0",
                    GDAL_HTTP_TIMEOUT=str(int(self.timeout_s)),
                ):
                    with rasterio.open(href) as ds:
                        return ds.crs

            crs = call_with_retry(
                read_crs, where, self.retry, what=f"CRS of item {it.id}",
                on_retry=lambda *_: clear_gdal_http_cache(),
            )  # fmt: skip
            if crs is None:
                raise PermanentAcquisitionError(
                    f"item {it.id!r} of {where} has no CRS: no {'/'.join(PROJ_KEYS)} in its "
                    f"metadata and none in its {self.asset!r} file; the catalog's item is broken: "
                    "report it to the catalog, or use another collection"
                )

    def _check_path(self, items: list, request: LayerRequest, where: Where) -> None:
        """Some item must cover the flight path (``request.must_cover``), else fail now."""
        if not request.must_cover:
            self.path_coverage = None
            return
        import shapely
        from shapely.geometry import shape

        geoms = [shape(it.geometry) for it in items if it.geometry]
        pts = shapely.points(np.asarray(request.must_cover, float))
        if not geoms:
            self.path_coverage = None
            return
        union = shapely.union_all(geoms)
        inside = shapely.covers(union, pts)
        self.path_coverage = float(inside.mean())
        if not inside.any():
            lon, lat = np.asarray(request.must_cover, float).T
            raise NoCoverageError(
                f"{where}: {len(items)} item(s) found ({[it.id for it in items[:5]]}) but none "
                f"covers the flight path (lon {lon.min():.5f}..{lon.max():.5f}, lat "
                f"{lat.min():.5f}..{lat.max():.5f}): use a collection that covers the site",
                0.0,
            )
        if not inside.all():
            log.warning(
                "%s: items cover %.0f%% of the flight path", where, 100 * self.path_coverage
            )

    # -- 2./3. lazy load
    def _src_nodata(self, items) -> float | int | None:
        """The product's nodata value.

        Configured, else the item's ``raster:bands``, else the collection's ``item_assets`` /
        ``summaries`` ``raster:bands``, else :data:`COLLECTIONS`.
        """
        if self.nodata is not None:
            return self.nodata
        coll = self.collection_json()
        summaries = (coll.get("summaries") or {}).get("raster:bands") or []
        for bands in (
            items[0].assets[self.asset].extra_fields.get("raster:bands"),
            self._collection_asset().get("raster:bands"),
            summaries,
        ):
            if bands and bands[0].get("nodata") is not None:
                return bands[0]["nodata"]
        return self.info.nodata

    def band_count(self, items) -> int:
        """Bands of the asset.

        The item's ``raster:bands`` / ``eo:bands``, else the collection's ``item_assets``,
        else 1.
        """
        return (
            asset_band_count(items[0].assets[self.asset].extra_fields)
            or asset_band_count(self._collection_asset())
            or 1
        )

    def lazy(self, request: LayerRequest, items: list):
        """A Dask-backed ``(bands, rows, cols)`` DataArray of the items on ``request.grid``."""
        import odc.stac
        from odc.geo.geobox import GeoBox

        grid = request.grid
        rows, cols = grid.shape
        gbox = GeoBox((rows, cols), grid.transform, grid.crs)
        src_nodata = self._src_nodata(items)
        n_bands = self.band_count(items)
        if n_bands > 1:
            items = [_with_raster_bands(it, self.asset, n_bands, src_nodata) for it in items]
        # a multi-band asset (NAIP's `image`: R, G, B, NIR) is addressed band by band in odc-stac,
        # which then takes each band's nodata from the item's raster:bands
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
            "date_rule": self.date_rule(request),
            "flight_date": request.flight_date.isoformat() if request.flight_date else None,
            "item_dates": {
                it.id: (t.date().isoformat() if (t := item_time(it)) else None)
                for it in items[:200]
            },
            "path_coverage": self.path_coverage,
            "nodata": da.attrs.get("src_nodata"),
            "bands": nb,
            "acquired": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        if self.info.dates == "product-year":
            provenance["product_year"] = product_year(items[0])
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
