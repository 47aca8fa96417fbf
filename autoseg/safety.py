"""Guards around a run: where it may write, who else is writing there, what it may record.

Three rules, written once and used by the CLI, the flows and every writer of a run record:

* :func:`check_output_location`: the output folder never overlaps the campaign or another input
  (either way round, after resolving symlinks), so a run cannot overwrite its ground truth;
* :class:`OutputLock`: one run at a time per output folder (an exclusive ``filelock`` on
  ``OUT/.autoseg.lock``; the holder's PID, host and start time in ``OUT/.autoseg.lock.json``
  name it to the run that is refused, and tell a dead holder from a live one);
* :func:`redact` / :func:`redact_url`: URLs lose their userinfo and query string (SAS tokens,
  signatures, API keys) before they reach ``run.json``, ``metrics.json``, the report or MLflow;
* :func:`check_untrusted_campaign`: a campaign from the inbox or the REST API reads only its own
  folder and the providers' endpoints unless :class:`SourcePolicy` (a deployment setting) says
  otherwise, and never makes the worker fetch from the local network.
"""

from __future__ import annotations

import datetime as _dt
import ipaddress
import json
import os
import re
import socket
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit, urlunsplit

from filelock import FileLock, Timeout

from autoseg.config import CampaignConfig, CampaignError

LOCK_NAME = ".autoseg.lock"
HOLDER_NAME = ".autoseg.lock.json"
REDACTED = "REDACTED"


# -- where a run may write ----------------------------------------------------------------------


class OutputLocationError(CampaignError):
    """The output folder overlaps an input of the run."""


def _is_url(value: str) -> bool:
    return "://" in value or value.startswith("/vsi")


def input_paths(root: Path, config: CampaignConfig) -> list[Path]:
    """The local inputs of a campaign: its folder and every local file ``campaign.yaml`` names.

    Args:
        root: the campaign folder.
        config: its configuration (with any source overrides applied).

    Returns:
        Absolute, symlink-resolved paths (URLs are not local inputs and are left out).
    """
    paths = [Path(root).resolve()]
    layers = [config.sources.landcover, config.sources.elevation, config.sources.imagery]
    named = [layer.path for layer in layers if layer is not None]
    named += [config.refinement.imagery, config.poses.geoid_grid]
    if config.refinement.preset and config.refinement.preset.endswith((".yaml", ".yml")):
        named.append(config.refinement.preset)
    for value in named:
        if value and not _is_url(value):
            path = Path(value)
            path = path if path.is_absolute() else Path(root) / path
            if path.exists() or os.sep in value:  # a bare grid name is looked up by PROJ
                paths.append(path.resolve())
    return paths


def check_output_location(out: str | Path, inputs: Iterable[str | Path]) -> Path:
    """Refuse an output folder that overlaps an input, in either direction.

    ``out`` inside an input folder (``--out CAMPAIGN/trajectories``) would overwrite ground truth
    and frames; an input inside ``out`` (``--out`` the campaign's parent) would have outputs and
    inputs share a tree. Both sides are resolved first, so a symlink cannot hide either case.

    Args:
        out: the output folder (need not exist yet).
        inputs: input folders and files (a file counts through its folder only when it lies
            inside ``out``).

    Returns:
        ``out`` resolved.

    Raises:
        OutputLocationError: one line naming both paths and the fix.
    """
    out_path = Path(out).expanduser().resolve()
    for item in inputs:
        path = Path(item).expanduser().resolve()
        inside = path.is_dir() and out_path.is_relative_to(path)
        if inside or path.is_relative_to(out_path):
            where = "inside" if inside else "around"
            raise OutputLocationError(
                f"output folder {out_path} lies {where} the input {path}; writing there could "
                "overwrite the campaign's frames or ground truth: choose an --out outside every "
                "input folder"
            )
    return out_path


# -- one run per output folder ------------------------------------------------------------------


class OutputLockedError(CampaignError):
    """Another run holds the output folder."""


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this host (another user's counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


class OutputLock:
    """An exclusive lock on an output folder for the length of a run (a context manager).

    The lock is an OS file lock (``filelock.FileLock`` on ``OUT/.autoseg.lock``): the kernel
    releases it when its process dies, even by ``kill -9``, so a crashed run never blocks the
    next one. The sidecar ``OUT/.autoseg.lock.json`` records the holder (PID, host, start time,
    what it runs, ``OUT`` resolved); a refused run names it, and says when that PID is gone on
    this host (then a process it started still holds the lock file open).

    Args:
        out: the output folder (created if missing).
        purpose: what the holder does, recorded in the sidecar (e.g. the campaign path).
        timeout: seconds to wait for the lock (0: refuse at once).
    """

    def __init__(self, out: str | Path, purpose: str = "", timeout: float = 0.0) -> None:
        self.out = Path(out)
        self.purpose = purpose
        self.timeout = timeout
        self._lock = FileLock(str(self.out / LOCK_NAME), timeout=timeout)
        #: the record of a holder that died holding the lock (kill -9), found on acquiring it
        self.previous: dict[str, Any] | None = None

    @property
    def holder_path(self) -> Path:
        """The sidecar naming the holder."""
        return self.out / HOLDER_NAME

    def holder(self) -> dict[str, Any] | None:
        """The recorded holder, or ``None`` when no sidecar is readable."""
        try:
            data = json.loads(self.holder_path.read_text())
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) else None

    def acquire(self) -> OutputLock:
        """Take the lock or raise :class:`OutputLockedError` naming the holder."""
        self.out.mkdir(parents=True, exist_ok=True)
        try:
            self._lock.acquire()
        except Timeout:
            raise OutputLockedError(self._refusal()) from None
        self.previous = self.holder()  # a clean release removes it: its holder died
        record = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "purpose": self.purpose,
            "out": str(self.out.resolve()),  # absolute, symlinks resolved
        }
        from autoseg.outputs import write_json  # outputs imports nothing from here

        write_json(self.holder_path, record)
        return self

    def annotate(self, **fields: Any) -> None:
        """Add ``fields`` (e.g. the run's MLflow id) to the holder record, for a later run.

        A run that finds :attr:`previous` can then close what the dead holder left open.
        """
        from autoseg.outputs import write_json

        write_json(self.holder_path, {**(self.holder() or {}), **fields})

    def _refusal(self) -> str:
        holder = self.holder()
        if not holder:
            who = "another process (no holder record)"
        else:
            who = f"pid {holder.get('pid')} on {holder.get('host')} since {holder.get('started')}"
            if holder.get("purpose"):
                who += f" ({holder['purpose']})"
            pid = holder.get("pid")
            if (
                holder.get("host") == socket.gethostname()
                and isinstance(pid, int)
                and not pid_alive(pid)
            ):
                who += "; that process is gone but a child it started still holds the lock"
        return (
            f"output folder {self.out} is in use by {who}; wait for that run to finish or "
            "choose another --out"
        )

    def release(self) -> None:
        """Release the lock (the sidecar is removed first, while the lock is still held)."""
        if self._lock.is_locked:
            holder = self.holder()
            if holder and holder.get("pid") == os.getpid():
                self.holder_path.unlink(missing_ok=True)
            self._lock.release()

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


# -- what a run may record ----------------------------------------------------------------------

#: a URL in free text; trailing punctuation (``,`` ``.`` ``)`` ...) is left to the prose
_URL = re.compile(r"\b[a-zA-Z][a-zA-Z0-9+.-]*://[^\s\"'<>]*[^\s\"'<>.,;:!?)\]]")


def redact_url(url: str) -> str:
    """``url`` without userinfo, query string or fragment (each replaced by ``REDACTED``).

    ``https://user:pw@host/a.tif?sig=abc`` -> ``https://REDACTED@host/a.tif?REDACTED``.
    """
    try:
        parts = urlsplit(url)
    except ValueError:
        return REDACTED
    netloc = parts.netloc
    if "@" in netloc:
        netloc = f"{REDACTED}@{netloc.rpartition('@')[2]}"
    query = REDACTED if parts.query else ""
    fragment = REDACTED if parts.fragment else ""
    return urlunsplit((parts.scheme, netloc, parts.path, query, fragment))


def redact_text(text: str) -> str:
    """``text`` with every URL in it redacted by :func:`redact_url`."""
    if "://" not in text:
        return text
    return _URL.sub(lambda m: redact_url(m.group(0)), text)


def redact(obj: Any) -> Any:
    """A copy of ``obj`` (JSON-like: mappings, sequences, scalars) with every URL redacted.

    Mapping keys are redacted too. Every writer of a run record (``run.json``, ``metrics.json``,
    MLflow parameters, hence the report that reads them) passes its data through here.
    """
    if isinstance(obj, str):
        return redact_text(obj)
    if isinstance(obj, Mapping):
        return {redact(k) if isinstance(k, str) else k: redact(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return tuple(redact(v) for v in obj)
    if isinstance(obj, list):
        return [redact(v) for v in obj]
    return obj


# -- what an untrusted campaign may make the worker read ----------------------------------------

#: Deployment settings (environment of the worker) that widen :class:`SourcePolicy`.
ALLOW_REMOTE_ENV = "AUTOSEG_ALLOW_REMOTE_SOURCES"
ALLOW_OUTSIDE_ENV = "AUTOSEG_ALLOW_OUTSIDE_PATHS"


class UntrustedInputError(CampaignError):
    """An untrusted campaign names something the deployment does not allow it to read."""


def _truthy(value: str | None) -> bool:
    return (value or "").strip().lower() in ("1", "true", "yes", "on")


@dataclass(frozen=True)
class SourcePolicy:
    """What a campaign that arrived through the inbox or the REST API may make the worker read.

    By default only files inside the campaign folder and the providers' own endpoints (the public
    Planetary Computer STAC API, Earth Engine). Addresses on the local network (loopback, private,
    link-local, multicast, reserved) are never fetched, whatever the policy.

    Attributes:
        allow_remote: URLs named by the campaign (``path: https://...``, ``url:``, ``sas_url:``)
            may be fetched (deployment setting ``AUTOSEG_ALLOW_REMOTE_SOURCES=1``).
        allow_outside: paths outside the campaign folder may be read
            (``AUTOSEG_ALLOW_OUTSIDE_PATHS=1``).
    """

    allow_remote: bool = False
    allow_outside: bool = False

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None) -> SourcePolicy:
        """The policy the deployment's environment sets."""
        env = os.environ if env is None else env
        return cls(_truthy(env.get(ALLOW_REMOTE_ENV)), _truthy(env.get(ALLOW_OUTSIDE_ENV)))


def _url_of(value: str) -> str | None:
    """The URL inside ``value`` (``/vsicurl/https://...`` -> ``https://...``), else ``None``."""
    match = re.search(r"[a-zA-Z][a-zA-Z0-9+.-]*://\S*", value)
    return match.group(0) if match else None


def local_network_address(host: str) -> str | None:
    """The first address of ``host`` on the local network (or unresolvable), else ``None``."""
    try:
        infos = socket.getaddrinfo(host, None, proto=socket.IPPROTO_TCP)
    except (socket.gaierror, UnicodeError):
        return "unresolvable"
    for info in infos:
        addr = ipaddress.ip_address(str(info[4][0]).split("%")[0])
        if (
            addr.is_loopback
            or addr.is_private
            or addr.is_link_local
            or addr.is_multicast
            or addr.is_reserved
            or addr.is_unspecified
        ):
            return str(addr)
    return None


def check_untrusted_campaign(  # noqa: C901 (one branch per kind of configured path or URL)
    root: str | Path, config: CampaignConfig, policy: SourcePolicy | None = None
) -> None:
    """Refuse what an untrusted campaign may not make the worker read or fetch.

    Checked: every ``sources`` layer (its ``path`` and any ``url``, ``sas_url``,
    ``service_account_key``, ``cache_dir`` option), ``refinement.imagery``, a preset file and
    ``poses.geoid_grid``.

    Raises:
        UntrustedInputError: naming the key, the value (redacted) and the deployment setting.
    """
    policy = policy or SourcePolicy.from_env()
    root = Path(root).resolve()
    named: list[tuple[str, str]] = []
    for kind in ("landcover", "elevation", "imagery"):
        layer = getattr(config.sources, kind)
        if layer is None:
            continue
        for key in ("path", "url", "sas_url", "service_account_key", "cache_dir"):
            value = layer.options.get(key)
            if isinstance(value, str):
                named.append((f"sources.{kind}.{key}", value))
    for key, value in (
        ("refinement.imagery", config.refinement.imagery),
        ("refinement.preset", config.refinement.preset),
        ("poses.geoid_grid", config.poses.geoid_grid),
    ):
        if value and (key != "refinement.preset" or value.endswith((".yaml", ".yml"))):
            named.append((key, value))
    for key, value in named:
        url = _url_of(value)
        if url is not None:
            if not policy.allow_remote:
                raise UntrustedInputError(
                    f"{key}: {redact_text(value)}: campaigns from the inbox or the REST API may "
                    f"not name URLs; the deployment allows them with {ALLOW_REMOTE_ENV}=1"
                )
            host = urlsplit(url).hostname or ""
            local = local_network_address(host)
            if local is not None:
                raise UntrustedInputError(
                    f"{key}: {redact_text(value)}: host {host!r} is on the local network or "
                    f"cannot be resolved ({local}); an untrusted campaign never makes the worker "
                    "fetch from it"
                )
            continue
        path = Path(value.removeprefix("/vsizip/").removeprefix("/vsigzip/"))
        if key == "poses.geoid_grid" and os.sep not in value:
            continue  # a grid name looked up in PROJ's folders
        real = (path if path.is_absolute() else root / path).resolve()
        if not real.is_relative_to(root) and not policy.allow_outside:
            raise UntrustedInputError(
                f"{key}: {value} resolves to {real}, outside the campaign {root}; campaigns from "
                "the inbox or the REST API read only their own folder; the deployment allows "
                f"other paths with {ALLOW_OUTSIDE_ENV}=1"
            )
