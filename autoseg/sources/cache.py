"""On-disk cache of acquired layers, as Cloud-Optimized GeoTIFFs you can open with any GIS.

Layout (one folder per provider, collection and asset, so it reads like a catalogue)::

    <root>/<provider>/<collection>/<asset>/<digest>.tif    the layer on the requested grid (COG)
    <root>/<provider>/<collection>/<asset>/<digest>.probs.tif   class probabilities, if any (COG)
    <root>/<provider>/<collection>/<asset>/<digest>.json   its key and provenance

    <root>/<provider>/<collection>/<asset>/.<digest>.lock  held while the entry is written

The digest is the SHA-256 of the canonical JSON of :class:`CacheKey` (provider, collection,
asset, bbox, CRS, resolution, date window, and the options that change pixels). A layer is
written window by window into a temporary tiled GeoTIFF, converted to a COG, then renamed into
place, so a crash never leaves a half-written entry that looks valid. The sidecar, written
last, holds the SHA-256 of each file of the entry (compared by
:func:`autoseg.outputs.checksum.digest_damage`): :meth:`RasterCache.get` checks them and
discards an entry that does not match (a truncated or damaged file, a COG without its sidecar),
so the provider fetches it again instead of using it.

An entry is written holding its lock file (``.<digest>.lock``, a ``flock`` the kernel releases
when the writer dies, kill -9 included). The temporaries of a killed writer
(``.<digest>.tif.<random>.tmp`` and the like) are removed at the next :meth:`RasterCache.get`
in that folder, entry by entry, once that entry's lock can be taken: a writer still at work
holds it, so its temporaries are never touched, whichever process or thread it is.

The entry's COG files are written and read by :mod:`autoseg.sources.cog` (its names are
re-exported here).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import rasterio
import rasterio.shutil
from filelock import FileLock, Timeout
from rasterio.windows import Window

from autoseg import settings
from autoseg.outputs.atomic import atomic_write, is_temporary
from autoseg.outputs.checksum import digest_damage
from autoseg.outputs.checksum import file_digest as file_digest  # re-exported (older imports)
from autoseg.sources.base import GeoRaster, GridSpec, LayerRequest
from autoseg.sources.cog import _tags, _tiled_writer, probs_path, read_cog, write_cog

CACHE_ENV = settings.CACHE_ENV

log = logging.getLogger(__name__)


def default_cache_dir() -> Path:
    """``$AUTOSEG_CACHE_DIR``, else ``$XDG_CACHE_HOME/autoseg/layers`` (``~/.cache/autoseg/layers``)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "autoseg" / "layers"


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "_"


@dataclass(frozen=True)
class CacheKey:
    """Everything that determines an acquired layer's pixels."""

    provider: str
    collection: str
    asset: str
    bbox: tuple[float, float, float, float]
    crs: str
    resolution: float
    date_window: tuple[str, str] | None
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def for_request(
        cls,
        provider: str,
        collection: str,
        asset: str,
        request: LayerRequest,
        dates: tuple[date, date] | None,
        **extra: Any,
    ) -> CacheKey:
        """The key of ``request`` for a provider (``extra``: endpoint, gsd, bands...)."""
        g = request.grid
        xmin, ymin, xmax, ymax = (round(float(v), 6) for v in g.bounds)
        return cls(
            provider=provider,
            collection=collection,
            asset=asset,
            bbox=(xmin, ymin, xmax, ymax),
            crs=str(g.crs),
            resolution=round(float(g.resolution), 9),
            date_window=(dates[0].isoformat(), dates[1].isoformat()) if dates else None,
            extra={k: v for k, v in sorted(extra.items()) if v is not None},
        )

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        d = asdict(self)
        d["bbox"] = list(self.bbox)
        d["date_window"] = list(self.date_window) if self.date_window else None
        return d

    @property
    def digest(self) -> str:
        """A stable 24-hex-digit id of the key."""
        text = json.dumps(self.as_dict(), sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    def __str__(self) -> str:
        return f"{self.provider}/{self.collection}/{self.asset}/{self.digest}"


class RasterCache:
    """The on-disk cache: :meth:`get` a layer by key, or :meth:`writer` / :meth:`put` one."""

    def __init__(self, root: Path | str | None = None):
        self.root = Path(root) if root is not None else default_cache_dir()

    def path(self, key: CacheKey) -> Path:
        """Where the COG of ``key`` lives (whether or not it exists yet)."""
        return (
            self.root
            / _safe(key.provider)
            / _safe(key.collection)
            / _safe(key.asset)
            / f"{key.digest}.tif"
        )

    def lock(self, key: CacheKey) -> FileLock:
        """The lock held while the entry of ``key`` is written (``.<digest>.lock`` beside it)."""
        p = self.path(key)
        p.parent.mkdir(parents=True, exist_ok=True)
        return FileLock(str(p.parent / f".{key.digest}.lock"))

    def remove_stale_temporaries(self, folder: Path) -> list[Path]:
        """Remove the temporaries of killed writers in an entry ``folder``; return them.

        A temporary of entry ``<digest>`` is removed only while this process holds that entry's
        lock (taken without waiting): a writer at work holds it, so its files are kept.
        """
        if not folder.is_dir():
            return []
        by_entry: dict[str, list[Path]] = {}
        for p in folder.iterdir():
            if is_temporary(p.name):
                by_entry.setdefault(p.name[1:].split(".", 1)[0], []).append(p)
        removed: list[Path] = []
        for digest, paths in sorted(by_entry.items()):
            lock = FileLock(str(folder / f".{digest}.lock"))
            try:
                lock.acquire(timeout=0)
            except Timeout:
                continue  # being written right now
            try:
                for p in sorted(paths):
                    if p.exists():  # listed before the lock: gone if its writer finished
                        p.unlink(missing_ok=True)
                        removed.append(p)
            finally:
                lock.release()
        for p in removed:
            log.warning("removed stale temporary %s (a writer killed mid-write)", p)
        return removed

    def get(self, key: CacheKey) -> GeoRaster | None:
        """The cached layer of ``key``, or ``None`` (absent, or discarded as damaged).

        Stale temporaries of killed writers in its folder are removed first
        (:meth:`remove_stale_temporaries`).
        """
        p = self.path(key)
        self.remove_stale_temporaries(p.parent)
        if not p.exists():
            return None
        problem = self.damage(key)
        if problem is not None:
            log.warning("cache entry %s is damaged (%s): discarded, fetching it again", p, problem)
            self.discard(key)
            return None
        return read_cog(p)

    def read_back(self, key: CacheKey) -> GeoRaster:
        """The entry of ``key`` just stored (:meth:`put`, :meth:`writer`), read as :meth:`get` does.

        Raises:
            OSError: the entry cannot be read back whole (:meth:`get` discarded it and logged why).
        """
        hit = self.get(key)
        if hit is None:
            raise OSError(
                f"cache entry {self.path(key)} was just written but cannot be read back whole "
                f"(see the warning above); check the disk under {self.root}"
            )
        return hit

    def damage(self, key: CacheKey) -> str | None:
        """What is wrong with the entry of ``key`` (``None``: whole, its checksums match)."""
        p = self.path(key)
        try:
            sums = json.loads(p.with_suffix(".json").read_text())["sha256"]
        except (OSError, ValueError, KeyError, TypeError):
            return "no readable sidecar with checksums"
        if not isinstance(sums, dict):
            return "no readable sidecar with checksums"
        return digest_damage({"data": p, "probabilities": probs_path(p)}, sums)

    def discard(self, key: CacheKey) -> None:
        """Remove the entry of ``key`` (sidecar first, so no half entry looks whole)."""
        p = self.path(key)
        for path in (p.with_suffix(".json"), p, probs_path(p)):
            path.unlink(missing_ok=True)

    def _sidecar(self, key: CacheKey, raster_meta: dict[str, Any]) -> None:
        p = self.path(key)
        pp = probs_path(p)
        sums = {
            "data": file_digest(p),
            "probabilities": file_digest(pp) if pp.exists() else None,
        }
        record = {"key": key.as_dict(), **raster_meta, "sha256": sums}
        with atomic_write(p.with_suffix(".json"), "w") as fh:  # a unique temporary, then rename
            fh.write(json.dumps(record, indent=2, default=str))

    def put(self, key: CacheKey, raster: GeoRaster) -> Path:
        """Store a layer held in memory; return its path."""
        p = self.path(key)
        with self.lock(key):
            write_cog(p, raster, _tags(raster.scheme, raster.coverage, raster.provenance))
            self._sidecar(
                key,
                {
                    "scheme": raster.scheme,
                    "coverage": raster.coverage,
                    "band_names": list(raster.band_names),
                    "provenance": raster.provenance,
                },
            )
        return p

    @contextlib.contextmanager
    def writer(
        self,
        key: CacheKey,
        grid: GridSpec,
        count: int,
        dtype: npt.DTypeLike,
        nodata: float | int | None,
        band_names: tuple[str, ...] = (),
        scheme: str | None = None,
    ) -> Iterator[WindowWriter]:
        """Write a layer window by window; the entry appears only when the block exits cleanly.

        Yields a :class:`WindowWriter`; set its ``coverage`` / ``provenance`` before leaving.
        """
        p = self.path(key)
        ww = WindowWriter(grid=grid)
        with self.lock(key):
            with _tiled_writer(
                p, count, dtype, nodata, grid.crs, grid.transform, grid.shape, band_names, None
            ) as ds:
                ww._ds = ds
                yield ww
                tags = _tags(scheme, ww.coverage, ww.provenance)
                ds.update_tags(**{k: json.dumps(v) for k, v in tags.items()})
            self._sidecar(
                key,
                {
                    "scheme": scheme,
                    "coverage": ww.coverage,
                    "band_names": list(band_names),
                    "provenance": ww.provenance,
                },
            )

    def entries(self) -> list[dict[str, Any]]:
        """The sidecars of every cached layer (for inspection)."""
        return [json.loads(p.read_text()) for p in sorted(self.root.rglob("*.json"))]


@dataclass
class WindowWriter:
    """Writes windows of one layer into its cache entry (see :meth:`RasterCache.writer`)."""

    grid: GridSpec
    coverage: float | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    _ds: rasterio.io.DatasetWriter | None = None

    def write(self, data: np.ndarray, row_off: int, col_off: int) -> None:
        """Write ``data`` ``(bands, rows, cols)`` at ``(row_off, col_off)`` of the grid."""
        assert self._ds is not None
        self._ds.write(data, window=Window(col_off, row_off, data.shape[-1], data.shape[-2]))


__all__ = [
    "CACHE_ENV",
    "CacheKey",
    "RasterCache",
    "WindowWriter",
    "default_cache_dir",
    "file_digest",
    "probs_path",
    "read_cog",
    "write_cog",
]
