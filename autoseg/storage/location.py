"""Where a campaign or an output folder lives: a local path or an object-store prefix.

:func:`parse_location` turns what a user types (``demo/campaign``, ``file:///data/c``,
``az://container/campaigns/site``, ``abfs://container@account.dfs.core.windows.net/prefix``,
``s3://bucket/prefix``, ``gs://bucket/prefix``) into a :class:`Location`: the store kind, the
bucket (an Azure container), the key prefix inside it, and for Azure an account named in the URL.
Nothing here touches the network or reads credentials (:mod:`autoseg.storage.credentials` does).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Literal
from urllib.parse import urlsplit

from autoseg.errors import UserInputError
from autoseg.safety import redact_url

Kind = Literal["file", "az", "s3", "gs"]

#: URL schemes accepted for each store kind (``abfs``/``abfss``/``adl`` are Azure's fsspec names)
SCHEMES: dict[str, Kind] = {
    "file": "file",
    "az": "az",
    "abfs": "az",
    "abfss": "az",
    "s3": "s3",
    "s3a": "s3",
    "gs": "gs",
    "gcs": "gs",
}


class LocationError(UserInputError):
    """A location that cannot be parsed (unknown scheme, no bucket, a parent reference)."""


@dataclass(frozen=True)
class Location:
    """A local folder or a prefix in a bucket / container.

    ``bucket`` is empty and ``prefix`` the absolute path for ``file``; ``prefix`` never starts or
    ends with ``/`` for the object stores.
    """

    kind: Kind
    bucket: str
    prefix: str
    #: Azure storage account named in the URL (``container@account.dfs.core.windows.net``)
    account: str | None = None

    @property
    def is_local(self) -> bool:
        """Whether this is a local folder (read with the ordinary file functions)."""
        return self.kind == "file"

    @property
    def path(self) -> Path:
        """The local folder (``file`` only)."""
        if not self.is_local:
            raise ValueError(f"{self.url} is not a local path")
        return Path(self.prefix)

    @property
    def url(self) -> str:
        """The canonical URL (``az://container/prefix``); holds no credential."""
        if self.is_local:
            return Path(self.prefix).as_uri()
        return f"{self.kind}://{self.bucket}/{self.prefix}".rstrip("/")

    @property
    def fs_path(self) -> str:
        """The path fsspec's filesystem for this store takes (``bucket/prefix``)."""
        if self.is_local:
            return self.prefix
        return f"{self.bucket}/{self.prefix}".rstrip("/")

    def child(self, *parts: str) -> Location:
        """The location ``parts`` below this one (``"a/b.png"`` or ``"a", "b.png"``)."""
        rel = "/".join(p.strip("/") for p in parts if p.strip("/"))
        if not rel:
            return self
        _check_parts(rel, self.url)
        if self.is_local:
            return Location("file", "", str(Path(self.prefix) / rel))
        joined = f"{self.prefix}/{rel}" if self.prefix else rel
        return Location(self.kind, self.bucket, joined, self.account)

    def relative(self, fs_path: str) -> str:
        """``fs_path`` (as fsspec lists it) relative to this location ('' for itself)."""
        base = self.fs_path.rstrip("/")
        path = fs_path.rstrip("/")
        if path == base:
            return ""
        if not path.startswith(base + "/"):
            raise ValueError(f"{fs_path} is not under {self.fs_path}")
        return path[len(base) + 1 :]

    def __str__(self) -> str:
        return self.url


def _check_parts(rel: str, where: str) -> None:
    if ".." in PurePosixPath(rel).parts:
        raise LocationError(f"{where}: {rel!r} must not contain '..'")


def is_remote(text: str | Path) -> bool:
    """Whether ``text`` names an object store (``az://``, ``s3://``...), not a local path."""
    if isinstance(text, Path) or "://" not in text:
        return False
    return SCHEMES.get(text.split("://", 1)[0].lower(), "file") != "file"


def parse_location(text: str | Path) -> Location:
    """Parse a location: a path, ``file://``, ``az://``, ``abfs(s)://``, ``s3://`` or ``gs://``.

    A plain path becomes an absolute ``file`` location. A query string or a userinfo part is
    refused: credentials come from the environment, never from the URL (so that no URL the run
    records carries one).

    Raises:
        LocationError: an unknown scheme, no bucket, a parent reference (``..``), a credential
            in the URL; the message says which forms are accepted.
    """
    if isinstance(text, Path) or "://" not in text:
        return Location("file", "", str(Path(text).expanduser().resolve()))
    scheme, _, rest = text.partition("://")
    kind = SCHEMES.get(scheme.lower())
    if kind is None:
        raise LocationError(
            f"{redact_url(text)!r}: unknown storage scheme {scheme!r}; use a path, file://, az://, abfs://, "
            "s3:// or gs://"
        )
    if kind == "file":
        return Location("file", "", str(Path(urlsplit(text).path).resolve()))
    parts = urlsplit(f"{kind}://{rest}")
    if parts.query or parts.fragment or (parts.username and kind != "az"):
        raise LocationError(
            f"{kind}://{parts.hostname or ''}/...: a URL must not carry a query string or a "
            "credential; set the store's environment variables instead (docs/operations.md)"
        )
    netloc = parts.netloc
    account = None
    if "@" in netloc:  # abfs://container@account.dfs.core.windows.net/prefix
        netloc, _, host = netloc.partition("@")
        account = host.split(".", 1)[0] or None
    bucket = netloc.strip()
    if not bucket:
        raise LocationError(
            f"{redact_url(text)!r}: no bucket / container; write {kind}://BUCKET/PREFIX"
        )
    prefix = parts.path.strip("/")
    _check_parts(prefix, f"{kind}://{bucket}")
    return Location(kind, bucket, prefix, account)
