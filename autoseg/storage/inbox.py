"""The inbox's view of a bucket prefix: one listing, one :class:`~autoseg.inbox.FolderScan` per campaign.

``az://container/inbox/<campaign>/...``: every first-level "folder" under the prefix is a
campaign (hidden names left out). A scan lists the whole prefix once; a campaign's files are its
objects with ``[size, ETag digest]`` (so two scans compare as the local inbox's size and mtime
do), its ``frames.csv`` files are read to find the listed frames not uploaded yet, and a
``READY`` object is the marker. The key that makes submission exactly-once is
:func:`listing_key`, a hash over the objects' names, sizes and ETags.
"""

from __future__ import annotations

import csv
import hashlib
import io
from collections.abc import Mapping
from typing import TYPE_CHECKING

from autoseg.storage.location import Location, parse_location
from autoseg.storage.store import ObjectInfo, Store

if TYPE_CHECKING:
    from autoseg.inbox import FolderScan


def _etag_number(etag: str | None) -> int:
    """An object's ETag as an integer (the ledger stores ``[size, number]`` per file)."""
    return int(hashlib.sha256((etag or "").encode()).hexdigest()[:15], 16)


def listing_key(files: Mapping[str, list[int]]) -> str:
    """The campaign's manifest hash: names, sizes and ETag digests of its objects."""
    digest = hashlib.sha256()
    for name in sorted(files):
        size, tag = files[name][:2]
        digest.update(f"{name}\0{size}\0{tag}\n".encode())
    return digest.hexdigest()


def _missing_frames(store: Store, traj: str, objects: Mapping[str, ObjectInfo]) -> str | None:
    """Why ``trajectories/<traj>`` is not complete yet (``None``: every listed frame is there)."""
    csv_name = f"trajectories/{traj}/frames.csv"
    if csv_name not in objects:
        return f"{csv_name} is not there yet"
    try:
        rows = list(
            csv.DictReader(io.StringIO(store.read_bytes(csv_name).decode()), skipinitialspace=True)
        )
    except (UnicodeDecodeError, csv.Error):
        return f"{csv_name} is not readable yet"
    listed = [str(r.get("frame") or "").strip() for r in rows]
    absent = [n for n in listed if n and f"trajectories/{traj}/{n}" not in objects]
    if absent:
        return (
            f"trajectories/{traj}: {len(absent)} of {len(listed)} listed frames not there yet "
            f"(first: {absent[0]})"
        )
    return None


def scan_campaign(store: Store, name: str, objects: Mapping[str, ObjectInfo]) -> FolderScan:
    """The scan of one campaign prefix from its objects (relative to the campaign)."""
    from autoseg.inbox import READY_MARKER, FolderScan

    files = {
        rel: [info.size, _etag_number(info.etag)]
        for rel, info in sorted(objects.items())
        if rel != READY_MARKER
    }
    missing = [] if "campaign.yaml" in files else ["campaign.yaml is not there yet"]
    trajs = sorted(
        {
            rel.split("/")[1]
            for rel in files
            if rel.startswith("trajectories/") and rel.count("/") >= 2
        }
    )
    if not trajs:
        missing.append("no trajectories/<id>/ folder yet")
    sub = store.sub(name)
    for traj in trajs:
        problem = _missing_frames(sub, traj, objects)
        if problem:
            missing.append(problem)
    return FolderScan(name, sub.loc.url, files, missing, READY_MARKER in objects)


def scan_prefix(inbox: str | Location) -> list[FolderScan]:
    """Every campaign under a bucket inbox prefix, scanned from one listing, in name order."""
    loc = inbox if isinstance(inbox, Location) else parse_location(inbox)
    store = Store(loc)
    groups: dict[str, dict[str, ObjectInfo]] = {}
    for rel, info in store.list().items():
        head, sep, rest = rel.partition("/")
        if sep and not head.startswith("."):
            groups.setdefault(head, {})[rest] = info
    return [scan_campaign(store, name, groups[name]) for name in sorted(groups)]
