"""Outputs written to an object store: each frame's files as it finishes, a manifest last.

A run whose ``--out`` is a store URL writes into a local staging folder
(:func:`prepare_outputs`, under the cache) exactly as a local run does; :data:`TARGET` in that
folder names the store prefix. :func:`publish_files` puts a finished frame's files there (one
whole-object put per file, the frame's record last, so a record in the store means the frame's
images are there); :func:`publish_outputs`, at the end of the run, puts whatever is not yet in the
store and then :data:`MANIFEST` (every object with its size and SHA-256), **last**: a reader that
waits for the manifest never sees half a campaign. A new run first removes the old manifest.

A rerun (on any machine) lists the prefix and copies back the objects its staging folder lacks
(checked against the previous manifest's SHA-256 when there is one), so finished frames are
reused as in a local rerun.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
from pathlib import Path

from autoseg.outputs.atomic import write_json
from autoseg.outputs.checksum import file_digest
from autoseg.storage.location import Location, is_remote, parse_location
from autoseg.storage.store import Store

#: in the staging folder: the store prefix it is published to
TARGET = ".store-target.json"
#: in the staging folder: ``<sha256>  <name>`` lines of the files published during the run
JOURNAL = ".store-published"
#: in the staging folder: the previous run's manifest (what the store held, with SHA-256)
PREVIOUS = ".store-previous.json"
#: the store's list of a finished run's objects, written last
MANIFEST = "manifest.json"


def staging_folder(loc: Location, cache: Path) -> Path:
    """The local folder of a remote output prefix: ``cache/stores/outputs/<hash>``."""
    key = hashlib.sha256(f"{loc.url}|{loc.account or ''}".encode()).hexdigest()[:16]
    return cache / "stores" / "outputs" / key


def target_of(out_dir: Path) -> Location | None:
    """The store prefix a staging folder publishes to (``None``: a plain local output)."""
    marker = Path(out_dir) / TARGET
    if not marker.is_file():
        return None
    return parse_location(json.loads(marker.read_text())["url"])


def read_manifest(store: Store) -> dict[str, dict[str, object]] | None:
    """The objects a store prefix's manifest lists (name -> size, sha256); ``None``: none."""
    if not store.exists(MANIFEST):
        return None
    data = json.loads(store.read_bytes(MANIFEST))
    return {o["name"]: o for o in data["objects"]}


def prepare_outputs(location: str | Location, cache: Path) -> Path:
    """The local staging folder of a remote ``--out``, holding what the store already has.

    The old manifest is removed first (the prefix is about to change); objects missing locally
    are copied back (those whose bytes do not match the old manifest are not).

    Raises:
        StorageError: the store cannot be listed or written (missing container, refused
            credential): one line, before any frame is labelled.
    """
    loc = location if isinstance(location, Location) else parse_location(location)
    store = Store(loc)
    previous = read_manifest(store)
    listing = store.list()
    dest = staging_folder(loc, cache)
    dest.mkdir(parents=True, exist_ok=True)
    for rel in sorted(listing):
        target = dest / rel
        if rel == MANIFEST or target.exists() or any(p.startswith(".") for p in Path(rel).parts):
            continue
        store.download(rel, target)
        known = previous.get(rel) if previous else None
        if known is not None and known.get("sha256") != file_digest(target):
            target.unlink()  # damaged or overwritten since: redo rather than trust
    write_json(dest / PREVIOUS, previous or {})
    store.remove(MANIFEST)
    write_json(dest / TARGET, {"url": loc.url})
    (dest / JOURNAL).unlink(missing_ok=True)
    return dest


def local_output(out: str | Path, cache: Path) -> Path:
    """``out`` as a local folder: a path resolved, a store URL's staging folder prepared."""
    if isinstance(out, str) and is_remote(out):
        return prepare_outputs(out, cache)
    return Path(out).resolve()


def _published(out_dir: Path, files: list[Path]) -> None:
    lines = "".join(f"{file_digest(f)}  {f.relative_to(out_dir).as_posix()}\n" for f in files)
    fd = os.open(out_dir / JOURNAL, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        os.write(fd, lines.encode())  # one append: lines from concurrent batches never mix
    finally:
        os.close(fd)


def publish_files(out_dir: Path, files: list[Path]) -> int:
    """Put ``files`` (under ``out_dir``, those that exist) into its store, the last one last.

    Nothing happens for a plain local output. Returns the number of objects put.
    """
    out_dir = Path(out_dir)
    target = target_of(out_dir)
    if target is None:
        return 0
    store = Store(target)
    done = [f for f in files if f.is_file()]
    rels = [f.relative_to(out_dir).as_posix() for f in done]
    if done:  # all but the last concurrently, then the last (a frame's record) once they are in
        store.write_many({r: f.read_bytes() for r, f in zip(rels[:-1], done[:-1], strict=True)})
        store.write_bytes(rels[-1], done[-1].read_bytes())
    _published(out_dir, done)
    return len(done)


def _output_files(out_dir: Path) -> list[Path]:
    """Every output file under ``out_dir`` (hidden files and folders left out: locks, temps)."""
    found = []
    for root, dirs, files in os.walk(out_dir):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        found += [Path(root) / n for n in sorted(files) if not n.startswith(".")]
    return found


def publish_outputs(out_dir: Path) -> dict[str, object] | None:
    """Put every output not yet in the store, then the manifest (last); return the manifest.

    ``None`` for a plain local output.
    """
    out_dir = Path(out_dir)
    target = target_of(out_dir)
    if target is None:
        return None
    store = Store(target)
    journal = out_dir / JOURNAL
    previous = out_dir / PREVIOUS
    published = {}
    if previous.is_file():  # what the store held before this run
        published = {k: str(v["sha256"]) for k, v in json.loads(previous.read_text()).items()}
    if journal.is_file():
        for line in journal.read_text().splitlines():
            digest, _, name = line.partition("  ")
            published[name] = digest
    listing = store.list()
    objects = []
    for f in _output_files(out_dir):
        rel = f.relative_to(out_dir).as_posix()
        digest = file_digest(f)
        size = f.stat().st_size
        there = listing.get(rel)
        if published.get(rel) != digest or there is None or there.size != size:
            store.upload(rel, f)
        objects.append({"name": rel, "size": size, "sha256": digest})
    manifest: dict[str, object] = {
        "version": 1,
        "url": target.url,
        "written": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "objects": objects,
    }
    store.write_bytes(MANIFEST, (json.dumps(manifest, indent=2) + "\n").encode())
    journal.unlink(missing_ok=True)
    write_json(previous, {o["name"]: o for o in objects})
    return manifest
