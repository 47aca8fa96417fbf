"""``open_source(provider, **options)``: a :class:`~autoseg.sources.base.RasterSource` from campaign.yaml.

Each provider validates its own keys of a ``sources:`` layer with a pydantic model
(:class:`LocalOptions`, :class:`PlanetaryComputerOptions`, :class:`EarthEngineOptions`); a
wrong or unknown key is a :class:`SourceOptionsError` naming the provider, the key and the fix::

    sources:
      landcover: {provider: planetary-computer, collection: io-lulc-annual-v02,
                  dates: [2023-01-01, 2023-12-31]}
      elevation: {provider: planetary-computer, collection: 3dep-seamless, gsd: 10}
"""

from __future__ import annotations

from datetime import date
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from autoseg.errors import AutosegError
from autoseg.sources.base import LayerKind, RasterSource
from autoseg.sources.cache import RasterCache
from autoseg.sources.retry import RetryPolicy

PROVIDERS = ("local", "planetary-computer", "earth-engine")


class SourceOptionsError(AutosegError, ValueError):
    """A ``sources:`` layer's options are invalid; the message names the key and the fix."""


class _Options(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RetryOptions(_Options):
    """``retries:`` exponential backoff with jitter (see :class:`~autoseg.sources.retry.RetryPolicy`)."""

    attempts: int = Field(5, ge=1, le=20)
    base_delay_s: float = Field(0.5, ge=0, le=60)
    max_delay_s: float = Field(30.0, ge=0, le=600)
    jitter: float = Field(0.5, ge=0, le=1)

    def policy(self, timeout_s: float = 30.0) -> RetryPolicy:
        """The policy object."""
        return RetryPolicy(
            self.attempts, self.base_delay_s, self.max_delay_s, self.jitter, timeout_s
        )


class _Cached(_Options):
    cache: bool = True
    cache_dir: str | None = None
    #: ``[start, end]``: always the search's date filter when given; without it each
    #: collection's date rule decides (docs/acquisition.md, "Dates")
    dates: tuple[date, date] | None = None
    retries: RetryOptions = RetryOptions()

    @field_validator("dates")
    @classmethod
    def _ordered(cls, v: tuple[date, date] | None) -> tuple[date, date] | None:
        if v is not None and v[0] > v[1]:
            raise ValueError(f"dates must be [start, end] with start <= end, got [{v[0]}, {v[1]}]")
        return v

    def raster_cache(self) -> RasterCache | None:
        """The cache to use (``None`` when ``cache: false``)."""
        return RasterCache(self.cache_dir) if self.cache else None


class LocalOptions(_Options):
    """``provider: local``: a GeoTIFF / COG path or URL."""

    path: str
    scheme: str | None = None
    bands: list[int] | None = None


class PlanetaryComputerOptions(_Cached):
    """``provider: planetary-computer``: a STAC API like Planetary Computer's (default: the public one)."""

    collection: str
    asset: str | None = None
    kind: LayerKind | None = None
    url: str = "https://planetarycomputer.microsoft.com/api/stac/v1"
    scheme: str | None = None
    gsd: float | None = Field(None, gt=0)
    nodata: float | None = None
    sign: Literal["auto", "all", "none"] = "auto"
    sas_url: str | None = None
    chunk: int = Field(1024, ge=64, le=8192)
    concurrency: int = Field(4, ge=1, le=32)
    min_coverage: float = Field(0.0, ge=0, le=1)
    timeout_s: float = Field(30.0, gt=0, le=600)
    max_items: int = Field(500, ge=1, le=10000)

    @field_validator("url", "sas_url")
    @classmethod
    def _http(cls, v: str | None) -> str | None:
        if v is not None and not v.startswith(("http://", "https://")):
            raise ValueError(f"must be an http(s) URL, got {v!r}")
        return v

    @model_validator(mode="after")
    def _collection_known(self) -> PlanetaryComputerOptions:
        from autoseg.sources.stac import COLLECTIONS

        info = COLLECTIONS.get(self.collection)
        if info is None and (self.asset is None or self.kind is None):
            raise ValueError(
                f"collection {self.collection!r} is not one autoseg knows ({sorted(COLLECTIONS)}); "
                "for another collection give `asset:` and `kind:` (landcover | elevation | imagery)"
            )
        if info is not None and self.scheme and info.scheme and self.scheme != info.scheme:
            raise ValueError(
                f"collection {self.collection!r} holds {info.scheme!r} classes, not {self.scheme!r}: "
                f"drop `scheme:` or set it to {info.scheme!r}"
            )
        if info is not None and self.gsd is not None and info.gsd and self.gsd not in info.gsd:
            raise ValueError(f"{self.collection} has gsd {list(info.gsd)}, not {self.gsd:g}")
        return self


class EarthEngineOptions(_Cached):
    """``provider: earth-engine``: Dynamic World V1 through earthengine-api."""

    collection: str = "GOOGLE/DYNAMICWORLD/V1"
    project: str | None = None
    service_account_key: str | None = None
    scheme: Literal["dynamic-world"] | None = None
    tile_size: int = Field(1024, ge=16, le=32768)
    max_concurrent: int = Field(4, ge=1, le=40)

    @field_validator("service_account_key")
    @classmethod
    def _exists(cls, v: str | None) -> str | None:
        if v is not None and not Path(v).expanduser().is_file():
            raise ValueError(f"service-account key file {v} does not exist")
        return v


OPTION_MODELS: dict[str, type[_Options]] = {
    "local": LocalOptions,
    "planetary-computer": PlanetaryComputerOptions,
    "earth-engine": EarthEngineOptions,
}


def _explain(provider: str, model: type[_Options], err: ValidationError) -> str:
    lines = []
    known = sorted(model.model_fields)
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(options)"
        if e["type"] == "extra_forbidden":
            lines.append(f"unknown option {loc!r}; {provider} takes {known}")
        elif e["type"] == "missing":
            lines.append(f"missing option {loc!r}")
        else:
            lines.append(f"{loc}: {e['msg']} (got {e.get('input')!r})")
    return f"sources: provider {provider!r}: " + "; ".join(lines)


def validate_options(provider: str, **options: Any) -> _Options:
    """Validate one layer's options for ``provider`` (raises :class:`SourceOptionsError`)."""
    model = OPTION_MODELS.get(provider)
    if model is None:
        raise SourceOptionsError(
            f"sources: unknown provider {provider!r}; use one of {list(PROVIDERS)}"
        )
    try:
        return model(**options)
    except ValidationError as e:
        raise SourceOptionsError(_explain(provider, model, e)) from None


def open_source(provider: str, **options: Any) -> RasterSource:
    """The raster source of ``provider`` configured by its validated ``options``."""
    opts = validate_options(provider, **options)
    if isinstance(opts, LocalOptions):
        from autoseg.sources.local import LocalSource

        return LocalSource(opts.path, scheme=opts.scheme, bands=opts.bands)
    if isinstance(opts, PlanetaryComputerOptions):
        from autoseg.sources.stac import PlanetaryComputerSource

        return PlanetaryComputerSource(
            opts.collection,
            asset=opts.asset,
            url=opts.url,
            kind=opts.kind,
            scheme=opts.scheme,
            gsd=opts.gsd,
            nodata=opts.nodata,
            dates=opts.dates,
            sign=opts.sign,
            sas_url=opts.sas_url,
            chunk=opts.chunk,
            concurrency=opts.concurrency,
            min_coverage=opts.min_coverage,
            retry=opts.retries.policy(opts.timeout_s),
            timeout_s=opts.timeout_s,
            cache=opts.raster_cache(),
            max_items=opts.max_items,
        )
    assert isinstance(opts, EarthEngineOptions)
    from autoseg.sources.earthengine import EarthEngineSource

    return EarthEngineSource(
        opts.collection,
        project=opts.project,
        service_account_key=opts.service_account_key,
        dates=opts.dates,
        tile_size=opts.tile_size,
        max_concurrent=opts.max_concurrent,
        retry=opts.retries.policy(),
        cache=opts.raster_cache(),
    )
