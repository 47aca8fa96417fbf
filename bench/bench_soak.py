"""Soak: one long campaign end to end, memory sampled, then a rerun (issue 18).

Runs ``autoseg run CAMPAIGN --out OUT`` (a real command, default refiner; ``--mlflow`` adds
tracking) and samples, every ``--every`` seconds, the resident memory of its whole process tree
(the CLI, the embedded Prefect server, any children; psutil) and the frames finished so far (frame
records under ``OUT/*/records``). Prints the wall time, the labelling throughput (first to last
record), the memory at 10 / 50 / 90 % of the frames and its slope over frames after the first
10 % (a least-squares line, MB per 1,000 frames: flat memory is ~0), whether every frame of the
campaign has a record and a label (no frame lost), then reruns the same command and prints how long
a rerun of the finished campaign takes and how many frames it reused.

    .venv/bin/python -c "from autoseg.synth import generate_campaign; \
        generate_campaign('/tmp/soak/campaign', seed=13, preset='demo', frames=667)"
    .venv/bin/python bench/bench_soak.py --campaign /tmp/soak/campaign --out /tmp/soak/out
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

VENV_BIN = Path(sys.executable).parent


def tree_rss_mb(proc: psutil.Process) -> float:
    """Resident memory (MB) of a process and all its descendants."""
    total = 0
    for p in [proc, *proc.children(recursive=True)]:
        try:
            total += p.memory_info().rss
        except psutil.Error:
            continue
    return total / 2**20


def records(out: Path) -> list[Path]:
    return list(out.glob("*/records/*.json"))


def run(cmd: list[str], out: Path, every: float) -> tuple[float, list[tuple[float, int, float]]]:
    """Run ``cmd``; ``(wall seconds, [(t, frames finished, tree RSS MB), ...])``."""
    t0 = time.perf_counter()
    # the command's output goes to a file: a pipe read only at the end fills up with the progress
    # bar's lines and blocks the run (every thread waits on tqdm's write lock)
    with tempfile.TemporaryFile("w+") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, text=True)
        ps = psutil.Process(proc.pid)
        samples = []
        while proc.poll() is None:
            samples.append((time.perf_counter() - t0, len(records(out)), tree_rss_mb(ps)))
            time.sleep(every)
        wall = time.perf_counter() - t0
        log.seek(0)
        output = log.read()
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{output[-3000:]}")
    print("\n".join(line for line in output.splitlines() if "frames:" in line or "mIoU" in line))
    return wall, samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--every", type=float, default=2.0, help="sampling interval, seconds")
    parser.add_argument("--mlflow", action="store_true", help="track the run in MLflow")
    args = parser.parse_args()
    from autoseg.campaign import load_campaign

    camp = load_campaign(args.campaign)
    n = camp.frame_count
    cmd = [str(VENV_BIN / "autoseg"), "run", str(args.campaign), "--out", str(args.out)]
    cmd.append("--mlflow" if args.mlflow else "--no-mlflow")
    print(f"campaign {camp.config.name}: {n} frames, {os.cpu_count()} CPUs, load {os.getloadavg()}")
    wall, samples = run(cmd, args.out, args.every)
    times = sorted(p.stat().st_mtime for p in records(args.out))
    span = times[-1] - times[0]
    print(
        f"first run: {wall:.1f} s wall, labelling {(len(times) - 1) / span:.2f} frames/s "
        f"(first to last record, {span:.1f} s), load after {os.getloadavg()[0]:.1f}"
    )
    frames = np.array([s[1] for s in samples], float)
    rss = np.array([s[2] for s in samples])
    for q in (0.1, 0.5, 0.9):
        i = int(np.searchsorted(frames, q * n))
        if i < len(rss):
            print(f"  tree RSS at {q:.0%} of the frames: {rss[i]:.0f} MB")
    late = frames >= 0.1 * n
    if late.sum() >= 3 and np.ptp(frames[late]) > 0:
        slope = np.polyfit(frames[late], rss[late], 1)[0] * 1000
        print(f"  RSS slope after 10 %: {slope:+.1f} MB per 1,000 frames (peak {rss.max():.0f} MB)")
    labels = list(args.out.glob("*/labels/*.png"))
    metrics = json.loads((args.out / "metrics.json").read_text())["frames"]
    print(
        f"  frames: {n} in the campaign, {len(times)} records, {len(labels)} label PNGs, "
        f"metrics done {metrics['done']} failed {metrics['failed']} skipped {metrics['skipped']}"
    )
    wall2, _ = run(cmd, args.out, args.every)
    again = json.loads((args.out / "metrics.json").read_text())["frames"]
    print(f"rerun of the finished campaign: {wall2:.1f} s wall, {again['reused']} frames reused")


if __name__ == "__main__":
    main()
