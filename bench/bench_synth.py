"""Generation time of the synthetic campaign per preset (``autoseg.synth.generate_campaign``).

Each preset is generated in a fresh Python process (cold: imports, world evaluation, rasters,
truth renders and frames), then once more in that process with another altitude mode (warm: the
per-seed world evaluation is cached in-process). Wall and CPU seconds are printed; on a shared
machine the wall time also counts waiting for the CPU, so compare CPU seconds across runs.

    .venv/bin/python bench/bench_synth.py                      # tiny, small, demo
    .venv/bin/python bench/bench_synth.py --presets demo --seed 0
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile

CHILD = r"""
import json, os, sys, time, tempfile
t0, c0 = time.perf_counter(), time.process_time()
from autoseg.synth import generate_campaign
t1, c1 = time.perf_counter(), time.process_time()
out = tempfile.mkdtemp(prefix="bench-synth-", dir=sys.argv[3])
generate_campaign(out + "/a", seed=int(sys.argv[2]), preset=sys.argv[1])
t2, c2 = time.perf_counter(), time.process_time()
generate_campaign(out + "/b", seed=int(sys.argv[2]), preset=sys.argv[1], altitude_mode="ellipsoid")
t3, c3 = time.perf_counter(), time.process_time()
print(json.dumps({"import": [t1 - t0, c1 - c0], "cold": [t2 - t1, c2 - c1], "warm": [t3 - t2, c3 - c2]}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", default="tiny,small,demo")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print("| preset | import s | cold generation s (wall / CPU) | warm (cached world) s (wall / CPU) |")
    print("|---|---:|---:|---:|")
    with tempfile.TemporaryDirectory(prefix="bench-synth-") as work:
        for preset in args.presets.split(","):
            res = subprocess.run([sys.executable, "-c", CHILD, preset, str(args.seed), work],
                                 check=True, capture_output=True, text=True)  # fmt: skip
            r = json.loads(res.stdout.strip().splitlines()[-1])
            print(f"| {preset} | {r['import'][0]:.1f} | {r['cold'][0]:.1f} / {r['cold'][1]:.1f} | "
                  f"{r['warm'][0]:.1f} / {r['warm'][1]:.1f} |")  # fmt: skip


if __name__ == "__main__":
    main()
