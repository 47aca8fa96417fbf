"""Generation time of the synthetic campaign per preset (``autoseg.synth.generate_campaign``).

Each preset is generated in a fresh Python process (cold: imports, world evaluation, rasters,
truth renders and frames), then once more in that process with another altitude mode (warm: the
per-seed world evaluation is cached in-process). Wall and CPU seconds are printed; on a shared
machine the wall time also counts waiting for the CPU, so compare CPU seconds across runs.

    .venv/bin/python bench/bench_synth.py                      # tiny, small, demo
    .venv/bin/python bench/bench_synth.py --presets demo --seed 0
    .venv/bin/python bench/bench_synth.py --segments small --seed 3   # scene difficulty

``--segments PRESET`` instead measures how well the pipeline's mask generators (SLIC,
Felzenszwalb, on the preprocessed frames) can follow the scene's class boundaries: the *oracle*
vote (each segment takes the majority of the ground truth) gives the best mIoU any vote over
those segments can reach, and the water pixels it flips (water <-> land, CM-3) per water pixel
measure how often segments straddle the water boundary.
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
r = {"import": [t1 - t0, c1 - c0], "cold": [t2 - t1, c2 - c1], "warm": [t3 - t2, c3 - c2]}
print(json.dumps(r))
"""


def segments(preset: str, seed: int) -> None:
    """Print the oracle-vote mIoU and the water-boundary straddle of SLIC and Felzenszwalb."""
    from pathlib import Path

    import cv2
    import numpy as np

    from autoseg import classes, thermal
    from autoseg.metrics import ConfusionAccumulator
    from autoseg.refine.base import vote
    from autoseg.refine.registry import make_generator
    from autoseg.synth import generate_campaign

    with tempfile.TemporaryDirectory(prefix="bench-synth-") as work:
        root = generate_campaign(Path(work) / "c", seed=seed, preset=preset).parent
        to3 = np.append(classes.lookup_table("cm6", "cm3"), np.zeros(250, np.uint8) + 255)
        print(f"{preset} seed {seed}: oracle vote over the mask generators' segments")
        print("| generator | oracle mIoU CM-6 | oracle mIoU CM-3 | water pixels flipped / water |")
        print("|---|---:|---:|---:|")
        for name in ("slic", "felzenszwalb"):
            gen = make_generator(name)
            acc6, acc3 = ConfusionAccumulator(6), ConfusionAccumulator(3)
            flipped = water = 0
            for traj in sorted((root / "trajectories").iterdir()):
                for f in sorted((traj / "frames").glob("*.png")):
                    seg = gen.generate(thermal.preprocess(thermal.read_frame(f)))
                    lab6 = cv2.imread(str(traj / "labels" / f.name), cv2.IMREAD_UNCHANGED)
                    lab3 = to3[lab6]
                    acc6.update(vote(lab6, seg), lab6)
                    v3 = vote(lab3, seg)
                    acc3.update(v3, lab3)
                    known = lab3 != 255
                    flipped += int((((lab3 == 0) != (v3 == 0)) & known).sum())
                    water += int((lab3 == 0).sum())
            print(f"| {name} | {acc6.mean_iou():.3f} | {acc3.mean_iou():.3f} | "
                  f"{flipped / max(water, 1):.3f} |")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", default="tiny,small,demo")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--segments", metavar="PRESET", help="scene difficulty instead of timing")
    args = parser.parse_args()
    if args.segments:
        segments(args.segments, args.seed)
        return
    print("| preset | import s | cold generation s (wall / CPU) | warm (cached) s (wall / CPU) |")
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
