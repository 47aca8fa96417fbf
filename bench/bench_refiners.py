"""Per-frame cost of the image-side stages on 640 x 512 thermal-like frames (CPU).

Stages: thermal preprocessing (percentile rescale + CLAHE), the SLIC and Felzenszwalb mask
generators (paper settings), the majority vote on a partition (SLIC's) and on a stack of 100
overlapping SAM-like masks. Each stage is timed on every frame (after one warm-up frame) and the
median, min and max per frame are printed.

Run: ``.venv/bin/python bench/bench_refiners.py [--frames 10] [--height 512 --width 640]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
from scipy import ndimage

from autoseg.refine.base import Segments, vote
from autoseg.refine.superpixels import FelzenszwalbGenerator, SlicGenerator
from autoseg.thermal import preprocess


def thermal_frame(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """A 16-bit frame: smooth background noise, warm/cold regions, a horizon, texture, noise."""
    h, w = shape
    img = 22000 + 1500 * ndimage.gaussian_filter(rng.normal(size=shape), 25) * 25
    yy, xx = np.mgrid[:h, :w]
    horizon = int(h * rng.uniform(0.1, 0.3))
    img[:horizon] = 15000 + 300 * ndimage.gaussian_filter(rng.normal(size=(horizon, w)), 10) * 10
    for _ in range(6):  # warm roofs / roads
        cy, cx = rng.uniform(horizon, h), rng.uniform(0, w)
        r = rng.uniform(15, 60)
        img[(yy - cy) ** 2 + (xx - cx) ** 2 < r**2] += rng.uniform(800, 2500)
    shore = (0.7 * h + 30 * np.sin(xx / 50.0)).astype(int)
    img[yy > shore] -= 1500  # cold water
    img += 200 * ndimage.gaussian_filter(rng.normal(size=shape), 2) * 2  # vegetation texture
    img = ndimage.gaussian_filter(img, 1.2) + rng.normal(scale=40, size=shape)
    return np.clip(img, 0, 65535).astype(np.uint16)


def projected_labels(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """CM-6-like projected labels: sky on top, land classes in blobs, water below, some unknown."""
    h, w = shape
    yy, xx = np.mgrid[:h, :w]
    field = ndimage.gaussian_filter(rng.normal(size=shape), 30)
    land = np.digitize(field, np.quantile(field, [0.3, 0.6, 0.8])) + 1  # 1..4
    labels = land.astype(np.uint8)
    labels[yy > (0.72 * h + 30 * np.sin(xx / 50.0 + 0.3))] = 0
    labels[: int(0.2 * h)] = 5
    labels[int(0.2 * h) : int(0.2 * h) + 6, : w // 3] = 255  # ground outside the rasters
    return labels


def sam_like_masks(rng: np.random.Generator, shape: tuple[int, int], n: int) -> Segments:
    """``n`` overlapping elliptical masks, from a third of the frame down to ~0.1 %, large first."""
    h, w = shape
    yy, xx = np.mgrid[:h, :w]
    areas = np.sort(np.exp(rng.uniform(np.log(0.001), np.log(0.3), size=n)))[::-1] * h * w
    masks = np.zeros((n, h, w), dtype=bool)
    for i, area in enumerate(areas):
        aspect = rng.uniform(0.4, 2.5)
        a = np.sqrt(area / np.pi * aspect)
        b = area / (np.pi * a)
        cy, cx = rng.uniform(0, h), rng.uniform(0, w)
        masks[i] = ((yy - cy) / b) ** 2 + ((xx - cx) / a) ** 2 <= 1.0
    return Segments(masks=masks)


def main() -> None:
    """Time every stage on ``--frames`` frames and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--height", type=int, default=512)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--masks", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    shape = (args.height, args.width)
    rng = np.random.default_rng(args.seed)
    slic, fz = SlicGenerator(), FelzenszwalbGenerator()
    times: dict[str, list[float]] = {}
    counts: dict[str, list[int]] = {"slic": [], "felzenszwalb": []}
    mask_stage = f"vote, {args.masks} overlapping masks"
    for i in range(args.frames + 1):  # frame 0 warms caches and imports up
        raw = thermal_frame(rng, shape)
        proj = projected_labels(rng, shape)
        masks = sam_like_masks(rng, shape, args.masks)
        t = [time.perf_counter()]
        img = preprocess(raw)
        t.append(time.perf_counter())
        slic_segs = slic.generate(img)
        t.append(time.perf_counter())
        fz_segs = fz.generate(img)
        t.append(time.perf_counter())
        vote(proj, slic_segs)
        t.append(time.perf_counter())
        vote(proj, fz_segs)
        t.append(time.perf_counter())
        vote(proj, masks)
        t.append(time.perf_counter())
        if i == 0:
            continue
        names = [
            "preprocess (percentile + CLAHE)",
            "SLIC (100 segments)",
            "Felzenszwalb (scale 1e4)",
            "vote, SLIC partition",
            "vote, Felzenszwalb partition",
            mask_stage,
        ]
        for name, t0, t1 in zip(names, t[:-1], t[1:], strict=True):
            times.setdefault(name, []).append(t1 - t0)
        counts["slic"].append(slic_segs.count)
        counts["felzenszwalb"].append(fz_segs.count)
    print(
        f"{args.frames} frames of {args.width} x {args.height}, CPU, "
        f"{os.cpu_count()} cores visible, numpy {np.__version__}"
    )
    print(f"{'stage':40s} {'median ms':>10s} {'min ms':>8s} {'max ms':>8s}")
    for name, values in times.items():
        ms = [1000 * v for v in values]
        print(f"{name:40s} {statistics.median(ms):10.1f} {min(ms):8.1f} {max(ms):8.1f}")
    for name, c in counts.items():
        print(
            f"segments per frame, {name}: median {statistics.median(c):.0f} "
            f"(min {min(c)}, max {max(c)})"
        )


if __name__ == "__main__":
    main()
