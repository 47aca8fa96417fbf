"""Per-frame cost of the safeguards and the confidence map on 640 x 512 frames (CPU).

Steps timed on every frame (after one warm-up frame), median / min / max printed:

* ``split``: splitting a SLIC partition by region (sky / ground) before the vote;
* ``vote plain`` and ``vote split``: the vote with purity on the partition and on the split one;
* ``protect``: the region and keep-a-class rules after a refiner;
* ``thermal``: the thermal agreement features alone (per-frame class-conditional histograms of
  the raw frame, :func:`autoseg.confidence.thermal_agreement`);
* ``contrast``: the local thermal contrast alone (31 and 63 pixel windows on a 4-pixel block
  grid, :func:`autoseg.confidence.local_thermal_contrast`);
* ``features``: the base confidence features (two distance transforms, the thermal agreement, the
  local contrast and array arithmetic, :func:`autoseg.confidence.base_features`);
* ``tables``: the shipped lookup-table model's probability from those features alone;
* ``confidence``: the whole uint8 confidence map with the shipped model (features + tables);
* ``logistic``: the whole map with a logistic model over the stacked features and hinges (the
  model shipped before the tables; :data:`autoseg.confidence.PRIOR_MODEL` has its cost).

The frames are the synthetic thermal-like frames of bench/bench_refiners.py, with a projected
label image of four classes, sky above the horizon and an unknown band under it.

Run: ``.venv/bin/python bench/bench_confidence.py [--frames 10]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_refiners import thermal_frame  # noqa: E402

from autoseg.confidence import (  # noqa: E402
    PRIOR_MODEL,
    PoseSigmas,
    base_features,
    confidence_map,
    local_thermal_contrast,
    model_for,
    probability,
    thermal_agreement,
)
from autoseg.refine.base import vote_with_purity  # noqa: E402
from autoseg.refine.regions import protect, split_segments  # noqa: E402
from autoseg.refine.superpixels import SlicGenerator  # noqa: E402
from autoseg.thermal import preprocess  # noqa: E402


def projected_frame(rng: np.random.Generator, shape: tuple[int, int]) -> tuple:
    """CM-6 projected labels, regions and depth of an oblique frame."""
    h, w = shape
    yy, xx = np.mgrid[:h, :w]
    horizon = int(h * rng.uniform(0.15, 0.25))
    labels = np.where(np.sin(xx / 40.0) + np.cos(yy / 30.0) > 0, 1, 2).astype(np.uint8)
    labels[yy > 0.7 * h + 30 * np.sin(xx / 50.0)] = 0
    labels[(yy // 60 + xx // 80) % 7 == 0] = 3
    labels[:horizon] = 5
    labels[horizon : horizon + 4] = 255
    regions = (yy < horizon).astype(np.uint8)
    depth = np.where(yy >= horizon + 4, 60.0 * h / np.maximum(yy - horizon, 1), 0.0)
    return labels, regions, depth.astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--height", type=int, default=512)
    parser.add_argument("--width", type=int, default=640)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    shape = (args.height, args.width)
    slic = SlicGenerator()
    model = model_for("cm6")
    times: dict[str, list[float]] = {
        k: []
        for k in (
            "split",
            "vote plain",
            "vote split",
            "protect",
            "thermal",
            "contrast",
            "features",
            "tables",
            "confidence",
            "logistic",
        )
    }
    for i in range(args.frames + 1):
        raw = thermal_frame(rng, shape)
        image8 = preprocess(raw)
        projected, regions, depth = projected_frame(rng, shape)
        segments = slic.generate(image8)
        t = [time.perf_counter()]
        split = split_segments(segments, regions)
        t.append(time.perf_counter())
        vote_with_purity(projected, segments)
        t.append(time.perf_counter())
        refined, purity = vote_with_purity(projected, split)
        t.append(time.perf_counter())
        refined = protect(projected, refined, regions).labels
        t.append(time.perf_counter())
        thermal_agreement(raw, refined)
        t.append(time.perf_counter())
        local_thermal_contrast(raw, refined)
        t.append(time.perf_counter())
        kw = dict(regions=regions, depth=depth, purity=purity, focal_px=600.0, thermal=raw)
        phi = base_features(projected, refined, sigmas=PoseSigmas(), **kw)
        t.append(time.perf_counter())
        probability(phi, refined, model)
        t.append(time.perf_counter())
        confidence_map(projected, refined, sigmas=PoseSigmas(), model=model, **kw)
        t.append(time.perf_counter())
        confidence_map(projected, refined, sigmas=PoseSigmas(), model=PRIOR_MODEL, **kw)
        t.append(time.perf_counter())
        if i == 0:
            continue  # warm-up
        for k, a, b in zip(times, t[:-1], t[1:], strict=True):
            times[k].append(b - a)
    print(f"model: {type(model).__name__}, {model.source}")
    print(f"{args.frames} frames of {args.width} x {args.height}, ms per frame (median min max):")
    for k, v in times.items():
        ms = [1e3 * x for x in v]
        print(f"  {k:<11} {statistics.median(ms):7.2f} {min(ms):7.2f} {max(ms):7.2f}")


if __name__ == "__main__":
    main()
