"""One writer per store output prefix, across machines: a lock object in the store itself.

The local :class:`~autoseg.safety.OutputLock` guards a staging folder on one machine only; two
machines writing one ``--out az://...`` prefix would not see each other. :class:`StoreLease`
puts :data:`LEASE_NAME` under the prefix with a **create-only** conditional write (Azure:
``upload_blob(overwrite=False)``, i.e. ``If-None-Match: *``; S3: ``PutObject`` with
``If-None-Match: *``): exactly one of two runs creates it, the other finds the holder and refuses
in one line naming it (host, pid, flow run, start, last heartbeat).

The object holds the holder's host, pid, flow run id, start time and a heartbeat, rewritten every
``heartbeat_s`` by a thread while the run lives, each rewrite conditional on the ETag of the last
(``If-Match``): a holder whose lease was taken over finds out at its next heartbeat. A lease is
**stale** when its heartbeat is older than ``stale_after_s`` (default :data:`STALE_AFTER_S`,
compared with this machine's clock: keep clocks within a minute) or its holder ran on this host
and its pid is gone; a stale lease is taken over with a warning, by a write conditional on the
stale object's ETag, so of two runs taking over at once one wins. :meth:`StoreLease.release`
(also on failure: a context manager) deletes the object if it is still ours.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from autoseg.safety import pid_alive, redact_text
from autoseg.storage.errors import StorageError
from autoseg.storage.location import Location, is_remote, parse_location
from autoseg.storage.store import Store

log = logging.getLogger(__name__)

#: the lock object under the output prefix (hidden: never staged, published nor in the manifest)
LEASE_NAME = ".autoseg-lease.json"
#: a heartbeat older than this (seconds) makes a lease stale
STALE_AFTER_S = 300.0
#: seconds between heartbeats
HEARTBEAT_S = 30.0

_PRECONDITION = {"ResourceExistsError", "ResourceModifiedError", "FileExistsError"}


class OutputLeasedError(StorageError):
    """Another run holds the store output prefix."""


def _precondition_failed(exc: BaseException) -> bool:
    """Whether ``exc`` is a refused conditional write (HTTP 409 / 412), by class or status."""
    names = {c.__name__ for c in type(exc).__mro__}
    if names & _PRECONDITION:
        return True
    status = getattr(exc, "status_code", None)
    text = str(exc)
    markers = ("PreconditionFailed", "ConditionNotMet", "pre-conditions you specified")
    return status in (409, 412) or any(m in text for m in markers)


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def _etag(result: Any) -> str | None:
    """The ETag in a put's response (adlfs: ``etag``; s3fs: ``ETag``)."""
    if not isinstance(result, dict):
        return None
    tag = result.get("etag") or result.get("ETag")
    return str(tag) if tag else None


class StoreLease:
    """The lock object of one store output prefix for the length of a run (a context manager).

    Args:
        store: the output prefix.
        purpose: what the holder does (recorded, named in a refusal).
        flow_run_id: the Prefect flow run holding it.
        stale_after_s: a heartbeat older than this makes the lease stale (taken over).
        heartbeat_s: seconds between heartbeats (0: no heartbeat thread, for tests).
        clock: seconds since the epoch (injectable for tests).
    """

    def __init__(
        self,
        store: Store,
        *,
        purpose: str = "",
        flow_run_id: str = "",
        stale_after_s: float = STALE_AFTER_S,
        heartbeat_s: float = HEARTBEAT_S,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.store = store
        self.stale_after_s = stale_after_s
        self.heartbeat_s = heartbeat_s
        self._clock = clock
        self.record: dict[str, Any] = {
            "token": uuid.uuid4().hex,
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "flow_run_id": flow_run_id,
            "purpose": redact_text(purpose),
            "started": _now(),
        }
        self._etag: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        #: set when a heartbeat found the lease taken over by another run
        self.lost = False
        #: the stale holder's record this lease took over, if any
        self.took_over: dict[str, Any] | None = None

    @property
    def url(self) -> str:
        """The lock object's URL (redacted)."""
        return redact_text(self.store.loc.child(LEASE_NAME).url)

    def _body(self) -> bytes:
        record = {**self.record, "heartbeat": self._clock(), "heartbeat_at": _now()}
        return (json.dumps(record, indent=2) + "\n").encode()

    def _put(self, **conditions: Any) -> bool:
        """One conditional put of the record; ``False`` when the store refused the condition."""
        path = self.store.loc.child(LEASE_NAME).fs_path
        body = self._body()

        def run() -> bool:
            try:
                self._etag = _etag(self.store.fs.pipe_file(path, body, **conditions))
            except Exception as exc:
                if _precondition_failed(exc):
                    return False
                raise
            return True

        return self.store.call("writing the lease", run, LEASE_NAME)

    def _create(self) -> bool:
        return self._put(mode="create")

    def _replace(self, etag: str) -> bool:
        """Overwrite the lease only if it still has ``etag`` (``If-Match``)."""
        if self.store.loc.kind == "az":
            from azure.core import MatchConditions

            return self._put(etag=etag, match_condition=MatchConditions.IfNotModified)
        return self._put(IfMatch=etag)

    def holder(self) -> tuple[dict[str, Any], str | None] | None:
        """The lease's record and ETag as the store has them (``None``: no lease)."""
        path = self.store.loc.child(LEASE_NAME).fs_path

        def run() -> tuple[dict[str, Any], str | None] | None:
            try:
                info = self.store.fs.info(path, refresh=True)
                data = self.store.fs.cat_file(path)
            except FileNotFoundError:
                return None
            tag = info.get("etag") or info.get("ETag")
            try:
                record = json.loads(data)
            except ValueError:
                record = {}
            return (record if isinstance(record, dict) else {}), tag

        self.store._invalidate()
        return self.store.call("reading the lease", run, LEASE_NAME)

    def stale(self, record: dict[str, Any]) -> str | None:
        """Why ``record``'s holder is gone (``None``: it is alive as far as we can tell)."""
        beat = record.get("heartbeat")
        if isinstance(beat, int | float):
            age = self._clock() - float(beat)
            if age > self.stale_after_s:
                return f"no heartbeat for {age:.0f} s (stale after {self.stale_after_s:.0f} s)"
        else:
            return "the lease object has no heartbeat"
        pid = record.get("pid")
        if record.get("host") == socket.gethostname() and isinstance(pid, int):
            if pid != os.getpid() and not pid_alive(pid):
                return f"pid {pid} on this host is gone"
        return None

    def _refusal(self, record: dict[str, Any]) -> str:
        who = f"pid {record.get('pid')} on {record.get('host')}"
        if record.get("flow_run_id"):
            who += f", flow run {record['flow_run_id']}"
        who += f", since {record.get('started')}, heartbeat {record.get('heartbeat_at')}"
        return (
            f"{redact_text(self.store.loc.url)} is being written by {who} ({self.url}); "
            "wait for that run to finish or choose another --out"
        )

    def acquire(self) -> StoreLease:
        """Take the lease, take over a stale one (warning), or raise :class:`OutputLeasedError`."""
        for _ in range(3):  # a lease released between our create and our read: create again
            if self._create():
                break
            found = self.holder()
            if found is None:
                continue
            record, tag = found
            why = self.stale(record)
            if why is None:
                raise OutputLeasedError(self._refusal(record))
            if tag is None or not self._replace(tag):
                raise OutputLeasedError(self._refusal(self.holder_record()))
            log.warning(
                "%s: took over the stale lease of pid %s on %s (flow run %s): %s",
                self.url,
                record.get("pid"),
                record.get("host"),
                record.get("flow_run_id") or "-",
                why,
            )
            self.took_over = record
            break
        else:
            raise OutputLeasedError(f"{self.url}: the lease kept changing; try again")
        if self.heartbeat_s > 0:
            self._thread = threading.Thread(target=self._beat, name="store-lease", daemon=True)
            self._thread.start()
        return self

    def holder_record(self) -> dict[str, Any]:
        """The current holder's record (empty when none)."""
        found = self.holder()
        return found[0] if found else {}

    def heartbeat(self) -> bool:
        """Refresh the heartbeat (conditional on our last ETag); ``False``: the lease was lost."""
        if self._etag is not None and self._replace(self._etag):
            return True
        found = self.holder()  # a put whose answer was lost still changed the ETag: ours?
        if found is not None and found[0].get("token") == self.record["token"] and found[1]:
            if self._replace(found[1]):
                return True
        self.lost = True
        log.error("%s: this run's lease was taken over by another run", self.url)
        return False

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat_s):
            try:
                if not self.heartbeat():
                    return
            except StorageError as exc:  # the store down longer than the retries: try later
                log.warning("%s: heartbeat failed: %s", self.url, exc)

    def release(self) -> None:
        """Stop the heartbeat and delete the lock object if it is still this run's."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=60)
            self._thread = None
        found = self.holder()
        if found is not None and found[0].get("token") == self.record["token"]:
            self.store.remove(LEASE_NAME)

    def __enter__(self) -> StoreLease:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


@contextmanager
def output_lease(
    out: str | Path | Location, *, purpose: str = "", flow_run_id: str = ""
) -> Iterator[StoreLease | None]:
    """Hold the lease of ``out`` when it is a store prefix (a local folder: nothing, ``None``).

    ``AUTOSEG_LEASE_STALE_S`` sets :attr:`StoreLease.stale_after_s`.
    """
    remote = isinstance(out, Location) and not out.is_local
    remote = remote or (isinstance(out, str) and is_remote(out))
    if not remote:
        yield None
        return
    loc = out if isinstance(out, Location) else parse_location(str(out))
    stale = float(os.environ.get("AUTOSEG_LEASE_STALE_S", STALE_AFTER_S))
    lease = StoreLease(
        Store(loc),
        purpose=purpose,
        flow_run_id=flow_run_id,
        stale_after_s=stale,
        heartbeat_s=min(HEARTBEAT_S, stale / 4),
    )
    with lease:
        yield lease
