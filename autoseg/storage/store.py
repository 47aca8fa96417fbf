"""One object store (or local folder) under a :class:`~autoseg.storage.location.Location`.

:class:`Store` lists, reads and writes objects by their name relative to the location, through the
store's fsspec filesystem (adlfs for ``az``, s3fs for ``s3``, gcsfs for ``gs``, the local file
system for ``file``). Every call goes through one retry layer (:class:`RetryPolicy` of
:mod:`autoseg.sources.retry`: exponential backoff with jitter) for connection errors, timeouts
and HTTP 408 / 429 / 5xx; a refused credential or a missing container fails at once. Failures are
one-line :class:`~autoseg.storage.errors.StorageError` naming the URL (redacted).

Writes are whole-object puts: an object appears complete under its name or not at all (a local
folder gets :func:`autoseg.outputs.atomic.write_bytes`).
"""

from __future__ import annotations

import logging
import random
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from autoseg.outputs.atomic import atomic_path, write_bytes
from autoseg.safety import redact_text
from autoseg.sources.retry import RetryPolicy
from autoseg.storage.credentials import storage_options
from autoseg.storage.errors import StorageError, classify, storage_error
from autoseg.storage.location import Location, parse_location

log = logging.getLogger(__name__)

T = TypeVar("T")

#: rides out a store that is down for about half a minute (waits 1, 2, 4, 8, 8, 8, 8 s, jittered)
STORE_RETRY = RetryPolicy(attempts=8, base_delay_s=1.0, max_delay_s=8.0, jitter=0.25)

_PROTOCOL = {"az": "abfs", "s3": "s3", "gs": "gcs", "file": "file"}


@dataclass(frozen=True)
class ObjectInfo:
    """One listed object: its size in bytes and the store's ETag (local files: mtime in ns)."""

    size: int
    etag: str | None


def filesystem(loc: Location, environ: Mapping[str, str] | None = None) -> Any:
    """The fsspec filesystem of ``loc``'s store, credentials from the environment.

    fsspec caches instances by their arguments, so this is cheap to call per object.
    """
    import fsspec  # type: ignore[import-untyped]

    options = storage_options(loc, environ)
    try:
        fs = fsspec.filesystem(_PROTOCOL[loc.kind], **options)
    except ImportError as exc:  # gcsfs is not in requirements.txt
        package = {"az": "adlfs", "s3": "s3fs", "gs": "gcsfs"}.get(loc.kind, "fsspec")
        raise StorageError(
            f"{loc.url}: {loc.kind}:// needs the {package} package ({exc}); pip install {package}"
        ) from None
    if loc.kind == "az" and not getattr(fs, "_autoseg_single_attempt", False):
        _single_attempt_azure(fs)
    return fs


def _single_attempt_azure(fs: Any) -> None:
    """Make adlfs' Azure client try each request once: :meth:`Store.call` is the retry layer.

    The Azure SDK's default policy retries a refused connection three times with 15-24 s waits
    (about 80 s per call) underneath any retry of ours; the client is rebuilt with the same URL
    and credential and ``retry_total=0``.
    """
    from azure.storage.blob.aio import BlobServiceClient

    old = fs.service_client
    fs.service_client = BlobServiceClient(
        account_url=old.url, credential=old.credential, retry_total=0
    )
    fs._autoseg_single_attempt = True


class Store:
    """Objects under one location, named by their path relative to it (``"t01/frames.csv"``)."""

    def __init__(
        self,
        loc: Location,
        fs: Any = None,
        *,
        policy: RetryPolicy = STORE_RETRY,
        sleep: Callable[[float], None] = time.sleep,
        rng: random.Random | None = None,
        environ: Mapping[str, str] | None = None,
    ):
        self.loc = loc
        self._environ = environ
        self._fs = fs
        self.policy = policy
        self._sleep = sleep
        self._rng = rng

    @classmethod
    def at(cls, location: str | Path | Location, **kwargs: Any) -> Store:
        """The store of ``location`` (parsed with :func:`parse_location` when a string)."""
        loc = location if isinstance(location, Location) else parse_location(location)
        return cls(loc, **kwargs)

    @property
    def fs(self) -> Any:
        """The fsspec filesystem (created on first use; a missing credential raises here)."""
        if self._fs is None:
            try:
                self._fs = filesystem(self.loc, self._environ)
            except StorageError:
                raise
            except PermissionError as exc:  # NoCredentialError: already one line
                raise storage_error(exc, self.loc, "opening the store") from None
        return self._fs

    def sub(self, rel: str) -> Store:
        """The store ``rel`` below this one, sharing the filesystem and the retry policy."""
        return Store(
            self.loc.child(rel),
            self._fs,
            policy=self.policy,
            sleep=self._sleep,
            rng=self._rng,
            environ=self._environ,
        )

    def _path(self, rel: str) -> str:
        return self.loc.child(rel).fs_path

    def call(self, what: str, fn: Callable[[], T], rel: str = "") -> T:
        """``fn()`` with retries on transient failures; any failure as a :class:`StorageError`."""
        where = self.loc.child(rel) if rel else self.loc
        for attempt in range(self.policy.attempts):
            try:
                return fn()
            except StorageError:
                raise
            except Exception as exc:
                kind = classify(exc)
                if kind != "transient" or attempt + 1 == self.policy.attempts:
                    raise storage_error(exc, where, what) from None
                wait = self.policy.delay(attempt, self._rng)
                log.warning(
                    "%s: %s failed (%s), retry %d/%d in %.1f s",
                    redact_text(where.url),
                    what,
                    type(exc).__name__,
                    attempt + 1,
                    self.policy.attempts - 1,
                    wait,
                )
                self._sleep(wait)
                self._invalidate()
        raise AssertionError("unreachable")  # pragma: no cover

    def _invalidate(self) -> None:
        invalidate = getattr(self._fs, "invalidate_cache", None)
        if invalidate is not None:
            invalidate()

    def list(self) -> dict[str, ObjectInfo]:
        """Every object below the location (recursive): relative name -> size and ETag.

        An absent prefix lists as empty; an absent container or bucket raises
        :class:`~autoseg.storage.errors.StorageNotFoundError`.
        """

        def run() -> dict[str, ObjectInfo]:
            self._invalidate()
            if not self.loc.is_local and not self.fs.exists(self.loc.bucket):
                raise FileNotFoundError(f"ContainerNotFound: {self.loc.bucket}")
            try:
                found = self.fs.find(self.loc.fs_path, detail=True)
            except FileNotFoundError:
                if self.loc.is_local:
                    return {}
                raise
            out = {}
            for path, info in found.items():
                if info.get("type") == "directory":
                    continue
                rel = self.loc.relative(path)
                etag = info.get("etag") or info.get("ETag") or _local_tag(info)
                out[rel] = ObjectInfo(
                    int(info.get("size") or 0), str(etag).strip('"') if etag else None
                )
            return out

        return self.call("listing", run)

    def exists(self, rel: str) -> bool:
        """Whether the object ``rel`` exists."""
        return bool(self.call("looking up", lambda: self.fs.exists(self._path(rel)), rel))

    def read_bytes(self, rel: str = "") -> bytes:
        """The bytes of object ``rel`` (``""``: the location itself is the object)."""
        return bytes(self.call("reading", lambda: self.fs.cat_file(self._path(rel)), rel))

    def write_bytes(self, rel: str, data: bytes) -> None:
        """Put ``data`` as object ``rel`` in one request (it appears whole or not at all)."""
        if self.loc.is_local:
            self.call("writing", lambda: write_bytes(self._path(rel), data), rel)
            return
        self.call("writing", lambda: self.fs.pipe_file(self._path(rel), data), rel)

    def write_many(self, items: Mapping[str, bytes]) -> None:
        """Put several objects, concurrently on an object store (each one whole-object put).

        Their order of appearance is not defined: put what must come last on its own afterwards.
        """
        if not items:
            return
        if self.loc.is_local or len(items) == 1:
            for rel, data in items.items():
                self.write_bytes(rel, data)
            return
        paths = {self._path(rel): data for rel, data in items.items()}
        self.call("writing", lambda: self.fs.pipe(paths), next(iter(items)))

    def upload(self, rel: str, local: Path) -> None:
        """Put the local file ``local`` as object ``rel`` (one whole-object put)."""
        self.write_bytes(rel, Path(local).read_bytes())

    def download(self, rel: str, local: Path) -> None:
        """Copy object ``rel`` to the local file ``local`` (atomically: whole or absent)."""
        data = self.read_bytes(rel)
        with atomic_path(local) as tmp:
            tmp.write_bytes(data)

    def remove(self, rel: str) -> None:
        """Delete object ``rel`` (absent: nothing happens)."""

        def run() -> None:
            try:
                self.fs.rm_file(self._path(rel))
            except FileNotFoundError:
                pass

        self.call("deleting", run, rel)


def _local_tag(info: Mapping[str, Any]) -> str | None:
    """A local file's stand-in for an ETag: its modification time in nanoseconds."""
    mtime = info.get("mtime")
    return None if mtime is None else str(int(float(mtime) * 1e9))


def read_url(url: str) -> bytes:
    """The bytes of the object at ``url`` (``az://container/key``, ``s3://...``, a path)."""
    return Store.at(url).read_bytes()
