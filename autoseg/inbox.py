"""The campaign inbox: which campaigns in a folder are ready, new, changed or invalid.

Field engineers copy campaign folders into an inbox (``INBOX/<campaign>/campaign.yaml`` ...). A
scheduled scan decides, per folder, what to do; this module is the decision, with no Prefect in
it (``flows/inbox.py`` acts on it).

A campaign is **ready** when its ``campaign.yaml`` and every frame its ``frames.csv`` files list
are present and no file of the folder changed (size, modification time) between two consecutive
scans, or at once when a ``READY`` marker file exists in it. A ready campaign is keyed by
:func:`autoseg.campaign.manifest_hash`; a key seen before is never submitted again, a new or
changed one is validated and submitted exactly once. An invalid campaign is recorded with its
error under its key and not validated again until its manifest changes.

The state lives in a small JSON ledger (``<state_dir>/ledger.json``, by default
``INBOX/.autoseg-inbox/``), written atomically after every change.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

from autoseg.campaign import manifest_hash
from autoseg.outputs.atomic import atomic_write

READY_MARKER = "READY"
STATE_DIR = ".autoseg-inbox"

Action = Literal["submit", "waiting", "invalid", "known", "known-invalid", "gave-up"]


@dataclass(frozen=True)
class FolderScan:
    """What one scan saw in a campaign folder.

    Attributes:
        name: the folder's name (the campaign's id in the inbox).
        path: the folder, or the campaign's URL in a bucket inbox.
        files: ``{relative path: [size, mtime_ns]}`` of every file in it (the marker excluded;
            a bucket's objects: ``[size, ETag digest]``).
        missing: problems that keep it from being complete (no ``campaign.yaml``, listed frames
            not there yet), in words.
        marker: whether a ``READY`` marker exists.
    """

    name: str
    path: Path | str
    files: dict[str, list[int]]
    missing: list[str]
    marker: bool


def scans(inbox: Path | str, state_dir: Path | None = None) -> list[FolderScan]:
    """One scan per campaign of an inbox folder, or of a bucket prefix (``az://``, ``s3://``...).

    A bucket inbox is listed once (:func:`autoseg.storage.inbox.scan_prefix`); credentials come
    from the store's environment and never appear in a scan.
    """
    if isinstance(inbox, str) and "://" in inbox:
        from autoseg.storage import is_remote
        from autoseg.storage.inbox import scan_prefix

        if is_remote(inbox):
            return scan_prefix(inbox)
    return [scan_folder(p) for p in discover(Path(inbox), state_dir)]


def scan_key(scan: FolderScan) -> str:
    """The version key of a ready campaign: its manifest hash (a bucket's: names, sizes, ETags)."""
    if isinstance(scan.path, str):
        from autoseg.storage.inbox import listing_key

        return listing_key(scan.files)
    return manifest_hash(scan.path)


def _listed_frames(trajectory: Path) -> list[Path] | None:
    """Frames ``frames.csv`` lists (None when it cannot be read yet: half-copied)."""
    try:
        with (trajectory / "frames.csv").open(newline="") as fh:
            rows = list(csv.DictReader(fh, skipinitialspace=True))
    except (OSError, csv.Error, UnicodeDecodeError):
        return None
    names = [str(r.get("frame") or "").strip() for r in rows]
    return [trajectory / n for n in names if n]


def scan_folder(path: Path) -> FolderScan:
    """Stat every file of a campaign folder and list what is still missing."""
    path = Path(path)
    files: dict[str, list[int]] = {}
    for dirpath, _dirs, names in os.walk(path):
        for n in names:
            p = Path(dirpath) / n
            rel = p.relative_to(path).as_posix()
            if rel == READY_MARKER:
                continue
            try:
                st = p.stat()
            except OSError:  # removed while scanning: it is being copied
                continue
            files[rel] = [st.st_size, st.st_mtime_ns]
    missing: list[str] = []
    if "campaign.yaml" not in files:
        missing.append("campaign.yaml is not there yet")
    trajectories = sorted(p for p in (path / "trajectories").glob("*") if p.is_dir())
    if not trajectories:
        missing.append("no trajectories/<id>/ folder yet")
    for traj in trajectories:
        listed = _listed_frames(traj)
        if listed is None:
            missing.append(
                f"trajectories/{traj.name}/frames.csv is not there (or not readable) yet"
            )
            continue
        absent = [f for f in listed if not f.is_file()]
        if absent:
            missing.append(
                f"trajectories/{traj.name}: {len(absent)} of {len(listed)} listed frames not "
                "there yet "
                f"(first: {absent[0].relative_to(traj).as_posix()})"
            )
    return FolderScan(path.name, path, files, missing, (path / READY_MARKER).exists())


def discover(inbox: Path, state_dir: Path | None = None) -> list[Path]:
    """Campaign folders of an inbox: its sub-folders, hidden ones and the state folder excluded."""
    inbox = Path(inbox)
    if not inbox.is_dir():
        raise FileNotFoundError(
            f"inbox {inbox} does not exist or is not a folder; create it or point the inbox flow's "
            "`inbox` parameter at the folder campaigns are copied into"
        )
    skip = Path(state_dir).resolve() if state_dir else None
    return sorted(
        p
        for p in inbox.iterdir()
        if p.is_dir() and not p.name.startswith(".") and p.resolve() != skip
    )


@dataclass
class Entry:
    """The ledger's record of one campaign folder.

    Attributes:
        status: ``waiting`` (seen, not ready), ``submitted``, ``invalid`` or ``gave-up``.
        key: manifest hash of the last submitted / invalid version.
        files: the last scan's file stats (readiness compares two scans).
        flow_run_id: id of the campaign flow run started for ``key``.
        error: why ``key`` is invalid, or why submitting it failed.
        attempts: failed submissions of ``key``.
        history: earlier submitted versions: ``[{key, flow_run_id, at}]``.
        updated: ISO time of the last change.
    """

    status: str = "waiting"
    key: str | None = None
    files: dict[str, list[int]] = field(default_factory=dict)
    flow_run_id: str | None = None
    error: str | None = None
    attempts: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)
    updated: str = ""


class Ledger:
    """The inbox's state: one :class:`Entry` per campaign folder, in a JSON file."""

    def __init__(self, path: Path, entries: dict[str, Entry] | None = None) -> None:
        self.path = Path(path)
        self.entries: dict[str, Entry] = entries or {}

    @classmethod
    def load(cls, path: Path) -> Ledger:
        """Read the ledger at ``path`` (empty when it does not exist)."""
        path = Path(path)
        if not path.exists():
            return cls(path)
        try:
            data = json.loads(path.read_text())
            entries = {k: Entry(**v) for k, v in data.get("campaigns", {}).items()}
        except (ValueError, TypeError) as exc:
            raise ValueError(
                f"inbox ledger {path} is corrupt ({exc}); move it away to rescan the inbox "
                "(campaigns already submitted are not run twice: their runs carry idempotency keys)"
            ) from exc
        return cls(path, entries)

    def save(self) -> None:
        """Write the ledger atomically."""
        data = {"version": 1, "campaigns": {k: asdict(v) for k, v in sorted(self.entries.items())}}
        with atomic_write(self.path, "w") as fh:
            json.dump(data, fh, indent=1)

    def entry(self, name: str) -> Entry:
        """The entry of ``name`` (created empty)."""
        return self.entries.setdefault(name, Entry())


@dataclass(frozen=True)
class Decision:
    """What to do with one campaign folder after a scan.

    Attributes:
        name: the folder's name.
        path: the folder.
        action: ``submit`` (new or changed, ready, valid), ``waiting`` (not ready), ``invalid``
            (newly found invalid), ``known`` (this version was submitted before),
            ``known-invalid`` (this version was found invalid before), ``gave-up`` (submitting
            it failed too often).
        key: the manifest hash (ready folders only).
        reason: why, in words.
    """

    name: str
    path: Path | str
    action: Action
    key: str | None = None
    reason: str = ""


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def plan(  # noqa: C901 (the inbox's state machine: one branch per folder state)
    inbox: Path | str,
    ledger: Ledger,
    validate: Callable[[Path | str], None],
    *,
    max_attempts: int = 3,
) -> list[Decision]:
    """Scan ``inbox`` and decide per campaign folder; updates the ledger's scans (not saved).

    Args:
        inbox: the inbox folder, or a bucket prefix URL (:func:`scans`).
        ledger: the state of earlier scans; its entries' ``files`` are replaced by this scan's.
        validate: raises ``ValueError`` (e.g. :class:`autoseg.config.CampaignError`) with a
            message when a campaign is invalid.
        max_attempts: failed submissions of one version before it is given up.

    Returns:
        One decision per folder, in name order. The caller submits the ``submit`` ones and
        records the outcome with :func:`record_submitted` / :func:`record_submit_failure`.
    """
    decisions: list[Decision] = []
    for scan in scans(inbox, ledger.path.parent):
        folder = scan.path
        entry = ledger.entry(scan.name)
        previous, entry.files = entry.files, scan.files
        if scan.missing and not (scan.marker and "campaign.yaml" in scan.files):
            entry.updated = entry.updated or _now()
            reason = "; ".join(scan.missing)
            if scan.missing and scan.files and "campaign.yaml" in scan.files:
                reason += f" (add an empty {READY_MARKER} file to process it as it is)"
            decisions.append(Decision(scan.name, folder, "waiting", reason=reason))
            continue
        if not scan.marker and previous != scan.files:
            decisions.append(
                Decision(
                    scan.name,
                    folder,
                    "waiting",
                    reason="complete, waiting one more scan for it to stay unchanged",
                )
            )
            continue
        try:
            key = scan_key(scan)
        except OSError as exc:  # a manifest file vanished mid-scan
            decisions.append(
                Decision(scan.name, folder, "waiting", reason=f"manifest unreadable ({exc})")
            )
            continue
        if entry.key == key:
            known: dict[str, Action] = {
                "submitted": "known",
                "invalid": "known-invalid",
                "gave-up": "gave-up",
            }
            action: Action = known.get(entry.status, "submit")
            if action != "submit":
                decisions.append(
                    Decision(
                        scan.name,
                        folder,
                        action,
                        key,
                        entry.error or f"flow run {entry.flow_run_id}",
                    )
                )
                continue
        try:
            validate(folder)
        except ValueError as exc:
            entry.status, entry.key, entry.error, entry.updated = "invalid", key, str(exc), _now()
            entry.attempts = 0
            decisions.append(Decision(scan.name, folder, "invalid", key, str(exc)))
            continue
        if entry.key != key:
            entry.attempts = 0
        entry.key, entry.status = key, "pending"
        if entry.attempts >= max_attempts:
            entry.status = "gave-up"
            decisions.append(Decision(scan.name, folder, "gave-up", key, entry.error or ""))
            continue
        decisions.append(
            Decision(
                scan.name,
                folder,
                "submit",
                key,
                "new campaign" if not entry.history else "changed campaign",
            )
        )
    return decisions


def pending(inbox: Path | str, ledger: Ledger) -> list[str]:
    """Why a scan would act now, per campaign folder; empty when it would change nothing.

    Read only and cheap (file stats against the ledger, no hashing, no validation): the check
    run between scans, so that an unchanged inbox creates no flow run. A folder is pending
    when its files differ from those the last scan recorded (new, being copied, changed: the
    scan must see it, twice for readiness) or when it is complete and unchanged but not yet
    submitted, invalid or given up (the scan would submit it, or retry a failed submission).
    A folder still missing the same files, and every settled one, is not.
    """
    reasons = []
    for scan in scans(inbox, ledger.path.parent):
        entry = ledger.entries.get(scan.name)
        if entry is None or entry.files != scan.files:
            reasons.append(f"{scan.name}: files changed since the last scan")
        elif scan.missing and not (scan.marker and "campaign.yaml" in scan.files):
            continue  # still waiting for the same files
        elif entry.status not in ("submitted", "invalid", "gave-up"):
            reasons.append(f"{scan.name}: complete and unchanged, not submitted yet")
    return reasons


def record_submitted(ledger: Ledger, decision: Decision, flow_run_id: str) -> None:
    """Note that ``decision``'s campaign version got flow run ``flow_run_id``."""
    entry = ledger.entry(decision.name)
    entry.status, entry.key, entry.flow_run_id, entry.error = (
        "submitted",
        decision.key,
        flow_run_id,
        None,
    )
    entry.attempts, entry.updated = 0, _now()
    entry.history.append({"key": decision.key, "flow_run_id": flow_run_id, "at": entry.updated})


def record_submit_failure(
    ledger: Ledger, decision: Decision, error: str, max_attempts: int = 3
) -> None:
    """Note a failed submission (retried on the next scans, ``max_attempts`` times in all)."""
    entry = ledger.entry(decision.name)
    entry.attempts += 1
    entry.error, entry.updated = f"submitting failed: {error}", _now()
    entry.status = "gave-up" if entry.attempts >= max_attempts else "pending"


def idempotency_key(decision: Decision) -> str:
    """The flow run's idempotency key: the server never creates two runs for one version."""
    return f"autoseg-inbox/{decision.name}/{decision.key}"


def output_folder(out_root: Path | str, decision: Decision) -> Path | str:
    """Where a submitted version's outputs go: ``OUT_ROOT/<campaign>/<key[:12]>``.

    A store URL ``out_root`` (``az://...``) gives a URL below it.
    """
    if isinstance(out_root, str) and "://" in out_root:
        return f"{out_root.rstrip('/')}/{decision.name}/{str(decision.key)[:12]}"
    return Path(out_root) / decision.name / str(decision.key)[:12]
