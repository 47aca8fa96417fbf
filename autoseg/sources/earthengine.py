"""The ``earth-engine`` provider: a Dynamic World V1 composite fetched pixel by pixel on the grid.

The composite over the area and date window is the **mode of ``label``** and the **mean of the 9
probability bands** (so the CRF gets probabilities), built as an Earth Engine expression and
fetched with ``ee.data.computePixels`` (NUMPY_NDARRAY) directly on the campaign's UTM grid, in tiles
under Earth Engine's request-size cap, at most ``max_concurrent`` requests in flight, each request
under the retry layer (quota / rate / 5xx errors retried, others fatal). Pixels no image covers
come back as nodata (255 / NaN).

Authentication (:func:`resolve_credentials`) follows the ``ee`` library's own order
(``ee.data.get_persistent_credentials``), after autoseg's explicit key file:

1. the ``service_account_key`` option, else ``$EE_SERVICE_ACCOUNT_KEY``: a Google credentials JSON
   (a service-account key or an ``authorized_user`` file), loaded with google.auth's loaders;
2. the Earth Engine stored credentials ``~/.config/earthengine/credentials`` (``earthengine
   authenticate``; ``ee.oauth.get_credentials_path()``);
3. Application Default Credentials (``google.auth.default``, in its order):
   ``$GOOGLE_APPLICATION_CREDENTIALS``, gcloud's ``application_default_credentials.json``
   (``gcloud auth application-default login``; under ``$CLOUDSDK_CONFIG`` or
   ``~/.config/gcloud``), the App Engine (first generation) identity, the metadata server
   (Compute Engine, Cloud Run, GKE service account).

Nothing found is an :class:`EarthEngineAuthError` listing every place looked, in order, and how to
fix it. Key contents (private keys, refresh tokens, client secrets) never appear in messages or logs.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, date, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from autoseg import classes
from autoseg.sources.base import (
    DEFAULT_WINDOW_DAYS,
    GeoRaster,
    GridSpec,
    LayerRequest,
    window_around,
)
from autoseg.sources.cache import CacheKey, RasterCache
from autoseg.sources.retry import (
    NoCoverageError,
    PermanentAcquisitionError,
    RetryPolicy,
    TransientAcquisitionError,
    Where,
    call_with_retry,
    is_transient,
)
from autoseg.sources.stac import wgs84_bbox

log = logging.getLogger(__name__)

DYNAMIC_WORLD = "GOOGLE/DYNAMICWORLD/V1"
#: Dynamic World's probability bands: its class names, in the dynamic-world scheme's id order 0..8
#: (one table: autoseg/data/classes.yaml).
PROB_BANDS: tuple[str, ...] = classes.scheme("dynamic-world").names
#: computePixels' documented limits: 48 MiB per response, 32768 pixels per side.
MAX_REQUEST_BYTES = 48 * 1024 * 1024
MAX_SIDE = 32768
LABEL_NODATA = 255
PROB_NODATA = -1.0


class EarthEngineAuthError(PermanentAcquisitionError):
    """No usable Earth Engine credentials; the message says where it looked and how to fix it."""


#: what to do when no credentials are found (every way, in the order they are tried).
HOW_TO_AUTHENTICATE = (
    "authenticate one of these ways: give a service-account key (or authorized_user) JSON as "
    "`service_account_key:` in the source options of campaign.yaml or as $EE_SERVICE_ACCOUNT_KEY; "
    "run `earthengine authenticate` (stores user credentials); set "
    "$GOOGLE_APPLICATION_CREDENTIALS to a credentials JSON; run `gcloud auth application-default "
    "login`; or run on a Google Cloud machine whose service account may use Earth Engine. "
    "Name the Cloud project Earth Engine bills as `project:` or $EE_PROJECT"
)
#: fields of a credentials JSON that are secret (never in a message or a log).
_SECRET_FIELDS = ("private_key", "private_key_id", "refresh_token", "client_secret", "token")
_PEM = re.compile(r"-----BEGIN [A-Z ]+-----.*?(?:-----END [A-Z ]+-----|$)", re.DOTALL)


@dataclass(frozen=True)
class ResolvedCredentials:
    """Credentials for ``ee.Initialize`` and where they came from (no secret in ``source``).

    Attributes:
        credentials: a ``google.auth.credentials.Credentials``.
        source: the place they were found, e.g. ``"$EE_SERVICE_ACCOUNT_KEY (/keys/sa.json)"``.
        kind: the credential type (``service_account``, ``authorized_user``, ``compute_engine``...).
        project: the Cloud project the credentials name (``None``: ``ee`` decides).
        path: the file they were read from (``None``: the metadata server).
        looked: the places looked before (and not used), in order, with why not.
    """

    credentials: Any
    source: str
    kind: str
    project: str | None = None
    path: Path | None = None
    looked: tuple[str, ...] = ()


def stored_credentials_path() -> Path:
    """Where ``earthengine authenticate`` stores the user's credentials (``ee``'s own path)."""
    import ee.oauth

    return Path(ee.oauth.get_credentials_path())


def gcloud_adc_path() -> Path:
    """The gcloud Application Default Credentials file (``$CLOUDSDK_CONFIG`` or ~/.config/gcloud)."""
    from google.auth import _cloud_sdk

    return Path(_cloud_sdk.get_application_default_credentials_path())


def _redact(text: str, secrets: tuple[str, ...] = ()) -> str:
    for secret in secrets:
        if secret:
            text = text.replace(secret, "<redacted>")
    return _PEM.sub("<redacted key>", text)


def _reason(e: BaseException, secrets: tuple[str, ...]) -> str:
    """google.auth's message and its cause (``DefaultCredentialsError(msg, cause)``), redacted."""
    parts = [str(a) for a in e.args if isinstance(a, (str, BaseException))] or [str(e)]
    return _redact(": ".join(parts), secrets)[:300]


def _secrets_of(path: Path) -> tuple[str, ...]:
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError):
        return ()
    if not isinstance(info, dict):
        return ()
    return tuple(str(info[k]) for k in _SECRET_FIELDS if isinstance(info.get(k), str))


def _kind(credentials: Any) -> str:
    module = type(credentials).__module__
    if module.startswith("google.oauth2.service_account"):
        return "service_account"
    if module.startswith("google.oauth2.credentials"):
        return "authorized_user"
    if module.startswith("google.auth.compute_engine"):
        return "compute_engine"
    return f"{module}.{type(credentials).__name__}"


def load_key_file(path: Path, label: str) -> ResolvedCredentials:
    """Credentials from a Google credentials JSON named explicitly (``label`` says by what).

    Service-account keys get Earth Engine's scopes; ``authorized_user`` files are used as they
    are (as google.auth does); other types (``external_account``, ``impersonated_service_account``)
    go through google.auth's generic loader.

    Raises:
        EarthEngineAuthError: the file is missing or is not a usable credentials JSON (the
            message names the file, never its contents).
    """
    import ee.oauth
    import google.auth
    from google.oauth2 import credentials as user_credentials
    from google.oauth2 import service_account

    where = f"{label} ({path})"
    if not path.is_file():
        raise EarthEngineAuthError(
            f"Earth Engine key file {path} (from {label}) does not exist; {HOW_TO_AUTHENTICATE}"
        )
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError):
        raise EarthEngineAuthError(
            f"Earth Engine key file {path} (from {label}) is not JSON; download a service-account "
            f"key from the Cloud console (IAM > Service accounts > Keys); {HOW_TO_AUTHENTICATE}"
        ) from None
    kind = info.get("type") if isinstance(info, dict) else None
    secrets = _secrets_of(path)
    try:
        if kind == "service_account":
            creds = service_account.Credentials.from_service_account_info(
                info, scopes=ee.oauth.SCOPES
            )
            return ResolvedCredentials(creds, where, kind, info.get("project_id"), path)
        if kind == "authorized_user":
            creds = user_credentials.Credentials.from_authorized_user_info(info)
            return ResolvedCredentials(creds, where, kind, info.get("quota_project_id"), path)
        with warnings.catch_warnings():  # google.auth.default does the same
            warnings.simplefilter("ignore", DeprecationWarning)
            creds, project = google.auth.load_credentials_from_file(
                str(path), scopes=ee.oauth.SCOPES
            )
        return ResolvedCredentials(creds, where, str(kind), project, path)
    except Exception as e:  # noqa: BLE001 - re-raised without key material
        reason = _reason(e, secrets)
        raise EarthEngineAuthError(
            f"Earth Engine key file {path} (from {label}, type {kind!r}) cannot be loaded: "
            f"{type(e).__name__}: {reason}; it must be a service-account key JSON (type "
            f"service_account) or an authorized_user JSON; {HOW_TO_AUTHENTICATE}"
        ) from None


def resolve_credentials(service_account_key: str | Path | None = None) -> ResolvedCredentials:
    """Find Earth Engine credentials in ``ee``'s order, after autoseg's explicit key file.

    1. ``service_account_key`` (the source option), else ``$EE_SERVICE_ACCOUNT_KEY``: a named key
       file must load (a broken one is an error, not a fall-through);
    2. ``ee``'s stored credentials (:func:`stored_credentials_path`) holding a refresh token, with
       the project ``earthengine set_project`` stored there (else gcloud ADC's quota project), as
       ``ee.data.get_persistent_credentials`` builds them;
    3. Application Default Credentials, ``google.auth.default`` (service accounts scoped for Earth
       Engine): ``$GOOGLE_APPLICATION_CREDENTIALS``, gcloud's ADC file, App Engine, the metadata
       server; the ADC file's quota project applied as ``ee`` does.

    Nothing here talks to Earth Engine; ``ee.Initialize`` checks the credentials.

    Raises:
        EarthEngineAuthError: nothing found (the message lists every place looked, in order), or
            an explicitly named file cannot be used.
    """
    import ee.oauth
    import google.auth
    import google.auth.exceptions
    from google.oauth2 import credentials as user_credentials

    looked: list[str] = []
    for label, value in (
        ("the `service_account_key:` option", service_account_key),
        ("$EE_SERVICE_ACCOUNT_KEY", os.environ.get("EE_SERVICE_ACCOUNT_KEY")),
    ):
        if value:
            r = load_key_file(Path(value).expanduser(), label)
            return ResolvedCredentials(
                r.credentials, r.source, r.kind, r.project, r.path, tuple(looked)
            )
        looked.append(f"{label}: not set")

    stored = stored_credentials_path()
    if stored.is_file():
        try:
            args = ee.oauth.get_credentials_arguments()
        except (OSError, ValueError):
            raise EarthEngineAuthError(
                f"Earth Engine stored credentials {stored} cannot be read as JSON; run "
                f"`earthengine authenticate` again (or delete the file); {HOW_TO_AUTHENTICATE}"
            ) from None
        if args.get("refresh_token"):
            creds = user_credentials.Credentials(None, **args)
            project = args.get("quota_project_id") or ee.oauth.get_appdefault_project()
            if project and project != creds.quota_project_id:
                creds = creds.with_quota_project(project)
            return ResolvedCredentials(
                creds,
                f"Earth Engine stored credentials ({stored})",
                "authorized_user",
                project,
                stored,
                tuple(looked),
            )
        looked.append(f"Earth Engine stored credentials {stored}: no refresh_token in it")
    else:
        looked.append(
            f"Earth Engine stored credentials {stored} (`earthengine authenticate`): none"
        )

    gac = os.environ.get("GOOGLE_APPLICATION_CREDENTIALS")
    adc_file = Path(gac).expanduser() if gac else gcloud_adc_path()
    adc_label = (
        f"$GOOGLE_APPLICATION_CREDENTIALS ({gac})"
        if gac
        else f"gcloud application-default credentials ({adc_file})"
    )
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", ".*(No project ID|quota project).*")
            warnings.simplefilter("ignore", DeprecationWarning)
            creds, _ = google.auth.default(scopes=ee.oauth.SCOPES)
    except google.auth.exceptions.DefaultCredentialsError as e:
        if gac or adc_file.is_file():  # a file google.auth would use is broken: say which
            reason = _reason(e, _secrets_of(adc_file))
            raise EarthEngineAuthError(
                f"{adc_label} cannot be used: {reason} (looked before: {'; '.join(looked)}); "
                "it must be a service-account key or authorized_user JSON (remove it or point "
                f"$GOOGLE_APPLICATION_CREDENTIALS elsewhere); {HOW_TO_AUTHENTICATE}"
            ) from None
        looked += [
            "$GOOGLE_APPLICATION_CREDENTIALS: not set",
            f"gcloud application-default credentials {adc_file} "
            "(`gcloud auth application-default login`): none",
            "App Engine (first generation) identity: not on App Engine",
            "the Compute Engine / Cloud Run metadata server: no answer",
        ]
        raise EarthEngineAuthError(
            "no Earth Engine credentials found; looked, in order: "
            + "; ".join(f"({i}) {p}" for i, p in enumerate(looked, 1))
            + f"; {HOW_TO_AUTHENTICATE}"
        ) from None
    project = ee.oauth.get_appdefault_project()
    if project and project != getattr(creds, "quota_project_id", None):
        if hasattr(creds, "with_quota_project"):
            creds = creds.with_quota_project(project)
    from_file = bool(gac) or adc_file.is_file()
    if not gac and from_file:
        looked.append("$GOOGLE_APPLICATION_CREDENTIALS: not set")
    elif not from_file:
        looked += [
            "$GOOGLE_APPLICATION_CREDENTIALS: not set",
            f"gcloud application-default credentials {adc_file}: none",
        ]
    return ResolvedCredentials(
        creds,
        adc_label if from_file else "the metadata server (this machine's service account)",
        _kind(creds),
        project or None,
        adc_file if from_file else None,
        tuple(looked),
    )


def plan_tiles(
    grid: GridSpec,
    bytes_per_pixel: int,
    tile_size: int | None = None,
    max_bytes: int = MAX_REQUEST_BYTES,
) -> list[tuple[int, int, int, int]]:
    """Split the grid into ``(row_off, col_off, rows, cols)`` tiles each under the request cap."""
    side = int(math.floor(math.sqrt(max_bytes / bytes_per_pixel)))
    side = min(side, MAX_SIDE, tile_size or MAX_SIDE)
    if side < 1:
        raise ValueError(f"tile_size must be >= 1, got {tile_size}")
    rows, cols = grid.shape
    return [
        (r, c, min(side, rows - r), min(side, cols - c))
        for r in range(0, rows, side)
        for c in range(0, cols, side)
    ]


class EarthEngineSource:
    """Dynamic World V1 (or another collection with the same bands) from Earth Engine.

    Args:
        collection: the image collection id.
        project: the Google Cloud project Earth Engine bills (``$EE_PROJECT`` by default).
        service_account_key: path of a service-account JSON key file.
        dates: date window used when the request has none.
        tile_size: largest tile side in pixels (also capped by the request-size limit).
        max_concurrent: computePixels requests in flight at once.
        retry: retry policy of each request.
        cache: where acquired layers are kept (``None``: no cache).
    """

    name = "earth-engine"

    def __init__(
        self,
        collection: str = DYNAMIC_WORLD,
        *,
        project: str | None = None,
        service_account_key: str | Path | None = None,
        dates: tuple[date, date] | None = None,
        tile_size: int | None = 1024,
        max_concurrent: int = 4,
        retry: RetryPolicy | None = None,
        cache: RasterCache | None = None,
    ):
        self.collection = collection
        self.project = project or os.environ.get("EE_PROJECT")
        self.service_account_key = service_account_key
        self.dates = dates
        self.tile_size = tile_size
        self.max_concurrent = max(1, int(max_concurrent))
        self.retry = retry or RetryPolicy()
        self.cache = cache
        self.requests: list[dict] = []

    # -- authentication
    def initialize(self) -> None:
        """Initialise ``ee`` once (no-op when it already is), or raise :class:`EarthEngineAuthError`.

        Credentials come from :func:`resolve_credentials`; the project is ``project`` (or
        ``$EE_PROJECT``), else the one the credentials name, else ``ee``'s own choice.
        ``ee.Initialize`` (its first requests refresh the token and fetch the API description)
        runs under the retry layer with ``ee``'s own retries off: a network failure is retried
        and ends as a :class:`TransientAcquisitionError`; a refused credential is an
        :class:`EarthEngineAuthError` at once.
        """
        import ee

        if ee.data.is_initialized():
            return
        found = resolve_credentials(self.service_account_key)
        log.info("Earth Engine credentials: %s from %s", found.kind, found.source)
        secrets = _secrets_of(found.path) if found.path else ()

        def init() -> None:
            try:
                ee.data.setMaxRetries(0)  # the retry layer around this call is the only one
                ee.Initialize(found.credentials, project=self.project or found.project)
            except Exception as e:  # noqa: BLE001 - re-raised without key material
                if is_transient(e):
                    raise TransientAcquisitionError(
                        f"Earth Engine could not be reached: {_redact(str(e), secrets)[:200]}"
                    ) from None
                reason = _redact(f"{type(e).__name__}: {e}", secrets)[:300]
                raise EarthEngineAuthError(
                    f"Earth Engine did not accept the {found.kind} credentials from "
                    f"{found.source}: {reason}; {HOW_TO_AUTHENTICATE}"
                ) from None

        call_with_retry(init, Where(self.name, self.collection), self.retry, what="ee.Initialize")

    # -- the expression
    def _dates(self, request: LayerRequest) -> tuple[date, date]:
        """The composite's date window.

        The request's explicit window, else the configured ``dates:``, else half a year either
        side of the flight (Dynamic World is per scene). Without a flight date (a relative pose clock) the year up to today is taken.
        """
        d = request.date_window or self.dates
        if d is not None:
            return d
        if request.flight_date is not None:
            return window_around(request.flight_date)
        today = datetime.now(UTC).date()
        return today - timedelta(days=2 * DEFAULT_WINDOW_DAYS), today

    def image(self, request: LayerRequest):
        """The composite ``ee.Image``: ``label`` (mode, 255 where no image) + 9 mean probabilities."""
        import ee

        start, end = self._dates(request)
        west, south, east, north = wgs84_bbox(request.grid)
        region = ee.Geometry.Rectangle([west, south, east, north], "EPSG:4326", False)
        col = (
            ee.ImageCollection(self.collection)
            .filterBounds(region)
            .filterDate(start.isoformat(), (end + timedelta(days=1)).isoformat())
        )
        label = (
            col.select("label")
            .reduce(ee.Reducer.mode())
            .rename("label")
            .unmask(LABEL_NODATA)
            .toUint8()
        )
        probs = col.select(list(PROB_BANDS)).mean().unmask(PROB_NODATA).toFloat()
        return label.addBands(probs)

    @staticmethod
    def grid_params(grid: GridSpec, row_off: int, col_off: int, rows: int, cols: int) -> dict:
        """ComputePixels' ``grid`` for one tile of ``grid``."""
        t = grid.transform
        return {
            "dimensions": {"width": cols, "height": rows},
            "affineTransform": {
                "scaleX": t.a,
                "shearX": t.b,
                "translateX": t.c + col_off * t.a,
                "shearY": t.d,
                "scaleY": t.e,
                "translateY": t.f + row_off * t.e,
            },
            "crsCode": grid.crs,
        }

    # -- cache
    def cache_parts(self, request: LayerRequest) -> CacheKey:
        """The full cache key of ``request``."""
        return CacheKey.for_request(
            self.name,
            self.collection,
            "label+probabilities",
            request,
            self._dates(request),
            composite="mode-label,mean-probabilities",
        )

    def cache_key(self, request: LayerRequest) -> str:
        """A stable string identifying the request's result."""
        return str(self.cache_parts(request))

    # -- read
    def read(self, request: LayerRequest) -> GeoRaster:
        """The composite on exactly ``request.grid``: label (uint8, 255 nodata) + probabilities."""
        if request.kind != "landcover":
            raise ValueError(
                f"earth-engine serves land cover ({self.collection}), not {request.kind!r}"
            )
        key = self.cache_parts(request)
        if self.cache is not None:
            hit = self.cache.get(key)
            if hit is not None:
                return hit
        import ee

        self.initialize()
        ee.data.setMaxRetries(0)  # the retry layer below is the only one
        dates = self._dates(request)
        where = Where(
            self.name,
            self.collection,
            tuple(round(v, 6) for v in wgs84_bbox(request.grid)),
            "WGS84 lon/lat",
            (dates[0].isoformat(), dates[1].isoformat()),
        )
        image = self.image(request)
        grid = request.grid
        tiles = plan_tiles(grid, 1 + 4 * len(PROB_BANDS), self.tile_size)
        rows, cols = grid.shape
        label = np.full((1, rows, cols), LABEL_NODATA, np.uint8)
        probs = np.full((len(PROB_BANDS), rows, cols), np.nan, np.float32)
        bands = ["label", *PROB_BANDS]

        def fetch(tile: tuple[int, int, int, int]) -> None:
            r, c, h, w = tile
            params = {
                "expression": image,
                "fileFormat": "NUMPY_NDARRAY",
                "grid": self.grid_params(grid, r, c, h, w),
                "bandIds": bands,
            }
            arr = call_with_retry(
                lambda: ee.data.computePixels(params),
                where,
                self.retry,
                what=f"computePixels tile at row {r}, col {c}",
            )
            if arr.shape != (h, w):
                raise PermanentAcquisitionError(
                    f"computePixels answered a {arr.shape} tile for a {(h, w)} request ({where})"
                )
            label[0, r : r + h, c : c + w] = arr["label"]
            for k, b in enumerate(PROB_BANDS):
                p = arr[b].astype(np.float32)
                p[p < 0] = np.nan
                probs[k, r : r + h, c : c + w] = p

        with ThreadPoolExecutor(min(self.max_concurrent, len(tiles))) as pool:
            list(pool.map(fetch, tiles))
        self.requests = [{"tiles": len(tiles)}]
        label[0][np.isnan(probs).all(axis=0) & (label[0] == 0)] = LABEL_NODATA
        coverage = float((label[0] != LABEL_NODATA).mean())
        if coverage == 0.0:
            raise NoCoverageError(
                f"no Dynamic World images for {where}: widen the date window", 0.0
            )
        if coverage < 1.0:
            log.warning("%s covers %.1f%% of the area; the rest is nodata", where, 100 * coverage)
        raster = GeoRaster(
            data=label,
            transform=grid.transform,
            crs=grid.crs,
            nodata=LABEL_NODATA,
            scheme="dynamic-world",
            band_names=PROB_BANDS,
            probabilities=probs,
            coverage=coverage,
            provenance={
                "provider": self.name,
                "collection": self.collection,
                "dates": list(where.dates or []),
                "composite": "mode(label), mean(probabilities)",
                "tiles": len(tiles),
                "acquired": datetime.now(UTC).isoformat(timespec="seconds"),
            },
        )
        if self.cache is not None:
            self.cache.put(key, raster)
            return self.cache.get(key)  # type: ignore[return-value]
        return raster
