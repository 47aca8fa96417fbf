"""Hostile inputs and kill -9, measured: prints the figures of docs/reliability.md.

    .venv/bin/python bench/bench_hostile.py [--kills 20]

1. YAML alias bombs and an oversized campaign.yaml: time until the refusal, peak memory growth;
2. kill -9 of a process holding an output folder's lock in the middle of an atomic write, N
   times: how often the next run could not take the lock, and the stale temporaries left
   before / after the next run's cleanup.
"""

from __future__ import annotations

import argparse
import resource
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autoseg.config import CampaignError, load_config  # noqa: E402
from autoseg.outputs import remove_stale_temporaries  # noqa: E402
from autoseg.safety import OutputLock, OutputLockedError  # noqa: E402
from tests.test_config import GOOD  # noqa: E402


def _bomb(levels: int) -> str:
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]")
    return GOOD + "\n".join(lines) + "\n"


def _refusal(path: Path) -> tuple[float, float, str]:
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    try:
        load_config(path)
        msg = "accepted"
    except CampaignError as e:
        msg = str(e).split(";")[0]
    dt = time.perf_counter() - t0
    grow = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    return dt, grow, msg


_HOLDER = textwrap.dedent(
    """
    import sys, time
    from autoseg.outputs import atomic_write
    from autoseg.safety import OutputLock
    lock = OutputLock(sys.argv[1], purpose="victim").acquire()
    with atomic_write(sys.argv[1] + "/t/overlays/f.png") as fh:
        fh.write(b"half")
        fh.flush()
        print("ready", flush=True)
        time.sleep(60)
    """
)


def main() -> None:
    """Run both measurements and print their figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=20)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        print("campaign.yaml refusals (time, peak RSS growth, message):")
        for levels in (9, 10):
            path = tmp / f"bomb{levels}.yaml"
            path.write_text(_bomb(levels))
            dt, grow, msg = _refusal(path)
            size = len(_bomb(levels)) - len(GOOD)
            print(f"  alias bomb, {levels} levels ({size} B of aliases): {dt * 1000:.1f} ms, "
                  f"+{grow:.0f} MB: {msg}")  # fmt: skip
        big = tmp / "big.yaml"
        big.write_text(GOOD + "synth:\n  blob: [" + "1, " * 17_000_000 + "1]\n")
        dt, grow, msg = _refusal(big)
        print(
            f"  {big.stat().st_size / 1e6:.0f} MB file: {dt * 1000:.1f} ms, +{grow:.0f} MB: {msg}"
        )

        print(f"kill -9 of a lock holder during an atomic write, {args.kills} times:")
        refused = stale_before = stale_after = 0
        t0 = time.perf_counter()
        for i in range(args.kills):
            out = tmp / f"out{i % 3}"
            proc = subprocess.Popen(
                [sys.executable, "-c", _HOLDER, str(out)], stdout=subprocess.PIPE, text=True
            )
            assert proc.stdout.readline().strip() == "ready"
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            stale_before += len(list(out.rglob("*.tmp")))
            try:
                with OutputLock(out, purpose="rerun"):
                    remove_stale_temporaries(out)
            except OutputLockedError:
                refused += 1
            stale_after += len(list(out.rglob("*.tmp")))
        per = (time.perf_counter() - t0) / args.kills
        print(f"  next run refused the lock: {refused} of {args.kills}")
        print(f"  stale temporaries: {stale_before} left by the kills, {stale_after} after reruns")
        print(f"  ({per:.2f} s per kill and rerun, interpreter start included)")


if __name__ == "__main__":
    main()
