"""What went wrong with a store, as one line naming the URL (redacted) and the fix.

:func:`classify` sorts an exception of adlfs / s3fs / gcsfs / the Azure SDK / botocore / aiohttp
into ``"auth"`` (a refused, expired or missing credential: HTTP 401 / 403,
``AuthenticationFailed``), ``"missing"`` (no such container, bucket or object: HTTP 404),
``"transient"`` (connection refused or reset, timeouts, HTTP 408 / 429 / 5xx: worth a retry) or
``"other"``; :func:`storage_error` turns it into the matching :class:`StorageError`. The classes
are looked up by name along the exception's MRO, so no SDK is imported to classify.
"""

from __future__ import annotations

import re
from typing import Literal

from autoseg.errors import AutosegError
from autoseg.safety import redact_text
from autoseg.sources.retry import TRANSIENT_STATUS, http_status, is_transient
from autoseg.storage.credentials import credential_hint
from autoseg.storage.location import Location

Kind = Literal["auth", "missing", "transient", "other"]

_AUTH = {
    "ClientAuthenticationError",
    "PermissionError",
    "NoCredentialsError",
    "PartialCredentialsError",
}
_MISSING = {"ResourceNotFoundError", "FileNotFoundError", "NoSuchBucket", "NoSuchKey"}
_TRANSIENT = {
    "ServiceRequestError",
    "ServiceResponseError",
    "ClientConnectionError",
    "ClientConnectorError",
    "ServerDisconnectedError",
    "EndpointConnectionError",
    "ConnectTimeoutError",
    "ReadTimeoutError",
    "ConnectionClosedError",
    "ConnectionError",
    "TimeoutError",
    "IncompleteReadError",
    "ResponseStreamingError",
}
_AUTH_TEXT = re.compile(
    r"AuthenticationFailed|AuthorizationFailure|AuthorizationPermissionMismatch|"
    r"InvalidAccessKeyId|SignatureDoesNotMatch|ExpiredToken|AccessDenied|Forbidden",
)
_MISSING_TEXT = re.compile(
    r"ContainerNotFound|NoSuchBucket|BlobNotFound|NoSuchKey|The specified container does not exist"
)


class StorageError(AutosegError, OSError):
    """A store could not be used; ``str(exc)`` names the URL (redacted) and the fix."""


class StorageAccessError(StorageError, PermissionError):
    """The store refused the credential (expired SAS token, wrong key) or none was given."""


class StorageNotFoundError(StorageError, FileNotFoundError):
    """No such container / bucket / object."""


class StorageUnavailableError(StorageError, ConnectionError):
    """The store stayed unreachable (or answered 5xx) through every retry."""


def _names(exc: BaseException) -> set[str]:
    return {c.__name__ for c in type(exc).__mro__}


def _chain(exc: BaseException) -> list[BaseException]:
    out: list[BaseException] = []
    cur: BaseException | None = exc
    while cur is not None and cur not in out and len(out) < 8:
        out.append(cur)
        cur = cur.__cause__ or cur.__context__
    return out


def classify(exc: BaseException) -> Kind:
    """Which kind of failure ``exc`` (or an exception it was raised from) is."""
    if isinstance(exc, StorageAccessError):
        return "auth"
    if isinstance(exc, StorageNotFoundError):
        return "missing"
    for e in _chain(exc):
        names, text = _names(e), str(e)
        status = http_status(e)
        if status in (401, 403) or names & _AUTH or _AUTH_TEXT.search(text):
            return "auth"
        if status == 404 or names & _MISSING or _MISSING_TEXT.search(text):
            return "missing"
        if status in TRANSIENT_STATUS or names & _TRANSIENT:
            return "transient"
    return "transient" if is_transient(exc) else "other"


def _code(exc: BaseException) -> str:
    for e in _chain(exc):
        code = getattr(e, "error_code", None)
        code = getattr(code, "value", code)
        status = http_status(e)
        if status is not None:
            return f"HTTP {status}" + (f" {code}" if code else "")
        m = _AUTH_TEXT.search(str(e)) or _MISSING_TEXT.search(str(e))
        if m:
            return m.group(0)
    return type(exc).__name__


def storage_error(exc: BaseException, loc: Location, what: str) -> StorageError:
    """``exc`` (raised while doing ``what`` at ``loc``) as a one-line :class:`StorageError`."""
    if isinstance(exc, StorageError):
        return exc
    kind = classify(exc)
    url = redact_text(loc.url)
    code = _code(exc)
    if kind == "auth":
        return StorageAccessError(
            f"{url}: the store refused the credential while {what} ({code}: expired or wrong "
            f"SAS token / key, or no rights on this container); {credential_hint(loc.kind)}"
        )
    if kind == "missing":
        return StorageNotFoundError(
            f"{url}: not found while {what} ({code}): check the container / bucket name and the "
            "prefix (the container must exist; autoseg does not create it)"
        )
    if kind == "transient":
        return StorageUnavailableError(
            f"{url}: the store stayed unreachable while {what} ({code}), through every retry; "
            "check the endpoint (AZURE_STORAGE_CONNECTION_STRING's BlobEndpoint, AWS_ENDPOINT_URL) "
            "and the network, then run again (finished frames are reused)"
        )
    detail = " ".join(redact_text(str(exc)).split())[:200]
    return StorageError(f"{url}: {what} failed ({type(exc).__name__}: {detail})")
