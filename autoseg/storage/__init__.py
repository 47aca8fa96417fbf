"""Object storage as a place for campaigns and outputs: ``az://``, ``s3://``, ``gs://``, paths.

- :mod:`~autoseg.storage.location`: parse a location into a typed :class:`Location`;
- :mod:`~autoseg.storage.credentials`: each store's credentials from its standard environment;
- :mod:`~autoseg.storage.errors`: one-line errors (refused credential, missing container,
  unreachable store) naming the URL, redacted;
- :mod:`~autoseg.storage.store`: :class:`Store`, list / read / whole-object put with retries;
- :mod:`~autoseg.storage.campaigns`: a campaign in a store, staged (small files) and streamed
  (frames);
- :mod:`~autoseg.storage.outputs`: outputs published per frame, a manifest written last.
- :mod:`~autoseg.storage.lease`: one writer per output prefix across machines (a lock object
  created with a create-only conditional put, heartbeat, stale takeover).

See docs/operations.md (Object storage) for the URL forms and the variables of each store.
"""

from autoseg.storage.credentials import NoCredentialError, credential_hint, storage_options
from autoseg.storage.errors import (
    StorageAccessError,
    StorageError,
    StorageNotFoundError,
    StorageUnavailableError,
    classify,
)
from autoseg.storage.location import Location, LocationError, is_remote, parse_location
from autoseg.storage.store import STORE_RETRY, ObjectInfo, Store, read_url

__all__ = [
    "STORE_RETRY",
    "Location",
    "LocationError",
    "NoCredentialError",
    "ObjectInfo",
    "StorageAccessError",
    "StorageError",
    "StorageNotFoundError",
    "StorageUnavailableError",
    "Store",
    "classify",
    "credential_hint",
    "is_remote",
    "parse_location",
    "read_url",
    "storage_options",
]
