"""Campaign throughput on a local Dask cluster of 1, 2 and 4 worker processes (issue 18).

Each measurement is a real ``autoseg run CAMPAIGN --out DIR --dask ADDRESS --no-mlflow`` (a fresh
output folder, the terrain cache warmed by the first run) against a ``distributed.LocalCluster``
of N single-threaded worker processes started here. Throughput is read off the run's own frame
records: ``(frames - 1) / (last record time - first record time)``, so the embedded Prefect
server's start, terrain loading and the report do not count; the whole command's wall time is
printed beside it. The same campaign labelled without Dask (``--workers 2`` threads in the flow's
process) is the baseline, measured in the same run.

    .venv/bin/python bench/generate_campaigns.py other /tmp/bd/other
    .venv/bin/python bench/bench_dask.py --campaign /tmp/bd/other --workers 1,2,4

Prints the load average with each figure: on the shared 2-core machine two workers is the most
that can scale; 4 shows what oversubscription costs.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

VENV_BIN = Path(sys.executable).parent


def record_span(out: Path) -> tuple[int, float]:
    """``(frames, seconds between the first and the last frame record)`` of a finished run."""
    times = sorted(p.stat().st_mtime for p in out.glob("*/records/*.json"))
    return len(times), (times[-1] - times[0]) if len(times) > 1 else 0.0


def run(campaign: Path, out: Path, extra: list[str], refiner: str) -> tuple[float, int, float]:
    """Run ``autoseg run`` once; ``(wall seconds, frames, frames per second of labelling)``."""
    cmd = [
        str(VENV_BIN / "autoseg"),
        "run",
        str(campaign),
        "--out",
        str(out),
        "--no-mlflow",
        "--refiner",
        refiner,
        *extra,
    ]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    frames, span = record_span(out)
    return wall, frames, (frames - 1) / span if span > 0 else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", type=Path, required=True)
    parser.add_argument("--workers", default="1,2,4", help="worker process counts, comma-separated")
    parser.add_argument("--refiner", default="auto")
    args = parser.parse_args()
    from distributed import LocalCluster

    work = Path(tempfile.mkdtemp(prefix="autoseg-bench-dask-"))
    print(f"campaign {args.campaign}, refiner {args.refiner}, {os.cpu_count()} CPUs")
    print("| runner | frames | labelling frames/s | command wall s | load (1 min) |")
    print("|---|---:|---:|---:|---:|")
    # warm the terrain cache, then the baseline: the flow's own threads
    run(args.campaign, work / "warm", ["--workers", "2"], args.refiner)
    wall, frames, fps = run(args.campaign, work / "threads", ["--workers", "2"], args.refiner)
    print(f"| 2 threads, no Dask | {frames} | {fps:.2f} | {wall:.1f} | {os.getloadavg()[0]:.1f} |")
    for n in (int(w) for w in args.workers.split(",")):
        with LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster:
            extra = ["--dask", str(cluster.scheduler_address), "--workers", str(n)]
            wall, frames, fps = run(args.campaign, work / f"dask{n}", extra, args.refiner)
        print(
            f"| Dask, {n} worker process{'es' if n > 1 else ''} | {frames} | {fps:.2f} | "
            f"{wall:.1f} | {os.getloadavg()[0]:.1f} |"
        )
    print(f"outputs under {work}")


if __name__ == "__main__":
    main()
