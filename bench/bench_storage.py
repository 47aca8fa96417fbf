"""Frames per second read from and written to a local Azurite against the local disk, one run.

    .venv/bin/python bench/bench_storage.py                       # generates the small campaign
    .venv/bin/python bench/bench_storage.py --campaign demo/campaign --frames 120

Starts Azurite (``.tools/``, installed by ``scripts/setup.sh``) on a free port of 127.0.0.1 with
its data in a temporary folder, uploads the campaign's frames, then, in one process:

- read: every frame decoded by :func:`autoseg.thermal.read_frame` from its file, and from its
  object URL (``az://bench/...``, through adlfs: one GET per frame, what a run from a store does);
- write: per frame, the five files a finished frame leaves (projected, labels, confidence,
  overlay PNGs and the record; here the frame's own PNG bytes x4 + a 2 kB JSON) written atomically
  to a local folder, and put as whole objects into Azurite (:meth:`autoseg.storage.Store.write_bytes`,
  one after another, and as :func:`autoseg.storage.outputs.publish_files` does per frame: the four
  images at once, then the record).

Prints frames/s and MB/s of each and the load average (the machine is shared: judge noise).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
AZURITE = ROOT / ".tools" / "node_modules" / ".bin" / "azurite-blob"
KEY = "Eby8vdM02xNOcqFlqUwJPLlmEtlCDXJ1OUzFT50uSRZ6IFsuFq2UVErCz4I6tq/K1SZFPTOtr/KBHBeksoGMGw=="


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start_azurite(data: Path) -> tuple[subprocess.Popen, str]:
    port = _free_port()
    proc = subprocess.Popen(
        [
            str(AZURITE),
            "--blobHost",
            "127.0.0.1",
            "--blobPort",
            str(port),
            "--location",
            str(data),
            "--skipApiVersionCheck",
            "--loose",
            "--silent",
            "--disableTelemetry",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    for _ in range(300):
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.1)
    conn = (
        f"DefaultEndpointsProtocol=http;AccountName=devstoreaccount1;AccountKey={KEY};"
        f"BlobEndpoint=http://127.0.0.1:{port}/devstoreaccount1;"
    )
    return proc, conn


def _rate(n: int, nbytes: int, seconds: float) -> str:
    return f"{n / seconds:7.1f} frames/s  {nbytes / seconds / 1e6:7.1f} MB/s  ({n} frames, {seconds:.2f} s)"


KINDS = ("projected", "labels", "confidence", "overlays")


def _time_writes(
    out_local: Path, out_az: Any, payloads: list[tuple[str, bytes]], record: bytes
) -> tuple[float, float, float]:
    """Seconds to write every frame's five files: to disk, to Azurite one by one, 4 at once."""
    from autoseg.outputs import write_bytes

    t = time.perf_counter()
    for stem, data in payloads:
        for kind in KINDS:
            write_bytes(out_local / "t" / kind / f"{stem}.png", data)
        write_bytes(out_local / "t" / "records" / f"{stem}.json", record)
    local = time.perf_counter() - t
    t = time.perf_counter()
    for stem, data in payloads:
        for kind in KINDS:
            out_az.write_bytes(f"t/{kind}/{stem}.png", data)
        out_az.write_bytes(f"t/records/{stem}.json", record)
    one_by_one = time.perf_counter() - t
    t = time.perf_counter()
    for stem, data in payloads:  # what publish_files does: 4 puts at once, then the record
        out_az.write_many({f"u/{kind}/{stem}.png": data for kind in KINDS})
        out_az.write_bytes(f"u/records/{stem}.json", record)
    return local, one_by_one, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--campaign", type=Path, help="a campaign folder (default: generate `small`)")
    ap.add_argument("--preset", default="small")
    ap.add_argument("--frames", type=int, default=0, help="at most this many frames (0: all)")
    args = ap.parse_args()
    if not AZURITE.exists():
        sys.exit(f"{AZURITE} is missing: run scripts/setup.sh (it installs Azurite with npm)")
    tmp = Path(tempfile.mkdtemp(prefix="bench-storage-"))
    proc, conn = _start_azurite(tmp / "azurite")
    os.environ["AZURE_STORAGE_CONNECTION_STRING"] = conn
    try:
        from azure.storage.blob import BlobServiceClient

        from autoseg import thermal
        from autoseg.campaign import load_campaign
        from autoseg.storage import Store

        campaign = args.campaign
        if campaign is None:
            from autoseg.synth import generate_campaign

            campaign = generate_campaign(tmp / "campaign", seed=3, preset=args.preset).parent
        frames = [f for t in load_campaign(campaign).trajectories for f in t.frames]
        frames = frames[: args.frames] if args.frames else frames
        BlobServiceClient.from_connection_string(conn).create_container("bench")
        store = Store.at("az://bench/campaign")
        rels = [f.path.relative_to(campaign).as_posix() for f in frames]
        for rel, f in zip(rels, frames, strict=True):
            store.write_bytes(rel, f.path.read_bytes())
        sizes = sum(f.path.stat().st_size for f in frames)
        urls = [store.loc.child(r).url for r in rels]
        record = b"{" + b'"x": 0, ' * 256 + b"}"

        t = time.perf_counter()
        for f in frames:
            thermal.read_frame(f.path)
        local_read = time.perf_counter() - t
        t = time.perf_counter()
        for u in urls:
            thermal.read_frame(u)
        az_read = time.perf_counter() - t

        payloads = [(f.stem, f.path.read_bytes()) for f in frames]
        written = sum(4 * len(b) + len(record) for _, b in payloads)
        local_write, az_write, az_write_many = _time_writes(
            tmp / "out", Store.at("az://bench/out"), payloads, record
        )

        n = len(frames)
        print(f"campaign {campaign}: {n} frames, {sizes / n / 1e3:.0f} kB per frame file")
        print(f"read   local disk {_rate(n, sizes, local_read)}")
        print(f"read   Azurite    {_rate(n, sizes, az_read)}")
        print(f"write  local disk {_rate(n, written, local_write)}  (5 files per frame)")
        print(f"write  Azurite    {_rate(n, written, az_write)}  (5 puts one after another)")
        print(
            f"write  Azurite    {_rate(n, written, az_write_many)}  (4 puts at once, then the record)"
        )
        print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(10)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
