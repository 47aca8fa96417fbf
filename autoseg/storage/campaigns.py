"""A campaign in an object store: its small files staged locally, its frames streamed.

:func:`stage_campaign` lists the campaign's prefix once and copies every object but the frames
and ground-truth labels (``campaign.yaml``, ``frames.csv``, the pose and gimbal logs, rasters,
camera files) into a local staging folder, with a :data:`MARKER` recording the campaign's URL and
the listing (names, sizes, ETags). :func:`autoseg.campaign.load_campaign` reads a staged folder
like any campaign folder; seeing the marker it gives each frame the URL of its object
(:attr:`autoseg.campaign.Frame.url`), which is read from the store when that frame is labelled
(:func:`autoseg.thermal.read_frame`): no frame is downloaded before its turn, and a worker reads
its frames directly from the store.

Restaging is cheap: a staged file whose object kept its ETag and size is not copied again; a
staged file whose object is gone is removed.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from autoseg.outputs.atomic import write_json
from autoseg.storage.location import Location, is_remote, parse_location
from autoseg.storage.store import ObjectInfo, Store

#: the staging folder's record of where it came from (URL and listing; no credential)
MARKER = ".store.json"

#: objects under ``trajectories/`` with these suffixes are frames or labels: streamed, not staged
STREAMED_SUFFIXES = (".png", ".tif", ".tiff")


@dataclass(frozen=True)
class RemoteCampaign:
    """Where a staged campaign lives: its URL and the objects listed when it was staged."""

    url: str
    objects: dict[str, ObjectInfo]

    def has(self, rel: str) -> bool:
        """Whether the campaign holds the object ``rel`` (``trajectories/t01/frames/a.png``)."""
        return rel in self.objects

    def url_of(self, rel: str) -> str:
        """The URL of the campaign's object ``rel``."""
        return f"{self.url}/{rel}"

    def manifest_hash(self) -> str:
        """A hash of the listing (names, sizes, ETags): changes when any object does."""
        digest = hashlib.sha256()
        for name in sorted(self.objects):
            info = self.objects[name]
            digest.update(f"{name}\0{info.size}\0{info.etag}\n".encode())
        return digest.hexdigest()


def streamed(rel: str) -> bool:
    """Whether the campaign object ``rel`` is read when needed instead of staged (a frame)."""
    parts = PurePosixPath(rel).parts
    return len(parts) > 2 and parts[0] == "trajectories" and rel.lower().endswith(STREAMED_SUFFIXES)


def staging_folder(loc: Location, cache: Path) -> Path:
    """The local folder a remote campaign is staged into: ``cache/stores/campaigns/<hash>``."""
    key = hashlib.sha256(f"{loc.url}|{loc.account or ''}".encode()).hexdigest()[:16]
    return cache / "stores" / "campaigns" / key


def remote_of(root: Path) -> RemoteCampaign | None:
    """The remote campaign a staging folder came from (``None``: an ordinary local folder)."""
    marker = Path(root) / MARKER
    if not marker.is_file():
        return None
    data = json.loads(marker.read_text())
    objects = {k: ObjectInfo(int(v["size"]), v.get("etag")) for k, v in data["objects"].items()}
    return RemoteCampaign(str(data["url"]), objects)


def stage_campaign(location: str | Location, cache: Path, store: Store | None = None) -> Path:
    """Stage a remote campaign's small files under ``cache``; return the staging folder.

    Raises:
        StorageError: the store cannot be listed or read (missing container, refused
            credential, unreachable): one line naming the URL.
        StorageNotFoundError: the prefix holds no ``campaign.yaml``.
    """
    from autoseg.storage.errors import StorageNotFoundError

    loc = location if isinstance(location, Location) else parse_location(location)
    store = store or Store(loc)
    listing = store.list()
    if "campaign.yaml" not in listing:
        raise StorageNotFoundError(
            f"{loc.url}: no campaign.yaml under this prefix ({len(listing)} objects); point at the "
            "folder that holds campaign.yaml and trajectories/"
        )
    dest = staging_folder(loc, cache)
    previous = remote_of(dest)
    old = previous.objects if previous is not None else {}
    for rel, info in sorted(listing.items()):
        if streamed(rel):
            continue
        target = dest / rel
        if old.get(rel) == info and target.is_file() and target.stat().st_size == info.size:
            continue
        store.download(rel, target)
    for staged in sorted(dest.rglob("*")) if previous is not None else []:
        rel = staged.relative_to(dest).as_posix()
        if staged.is_file() and rel != MARKER and rel not in listing:
            staged.unlink()  # removed from the store since: a stale copy must not be read
    record = {
        "url": loc.url,
        "objects": {k: {"size": v.size, "etag": v.etag} for k, v in sorted(listing.items())},
    }
    write_json(dest / MARKER, record)  # last: a folder with a marker is whole
    return dest


def local_campaign(campaign: str | Path, cache: Path) -> Path:
    """``campaign`` as a local folder: a path as given, a store URL staged under ``cache``."""
    if isinstance(campaign, str) and is_remote(campaign):
        return stage_campaign(campaign, cache)
    return Path(campaign)
