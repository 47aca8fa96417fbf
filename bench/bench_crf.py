"""Dense CRF land cover refinement: throughput, memory, scaling, tiling overhead.

    .venv/bin/python bench/bench_crf.py [--size 4096] [--tile 1024] [--skip-scaling]

Scene: a patch of the synth world (``autoseg.synth``, seed 0) at 1 m: NAIP-like RGB-NIR imagery,
the Dynamic-World-like 10 m product (label-only, confidence 0.8), 7 CRF classes, the paper's
RGB-NIR preset (4 bands), 5 mean-field iterations. Prints:

* throughput, Mpx/s per core, of one single-threaded CRF pass over 1024 x 1024;
* peak resident memory of one worker refining one default window (tile + 2 x halo), measured in a
  fresh process (``VmHWM``);
* wall time of ``refine_raster`` on ``size x size`` with 1 and 2 local workers;
* tiling overhead: tiled (1 worker) versus one untiled pass on 2048 x 2048, and the fraction of
  pixels where the two disagree.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
from affine import Affine

from autoseg.crf.dense import dense_crf, landcover_probabilities, load_preset
from autoseg.crf.tiles import RasterInputs, Window, default_halo, read_window, refine_raster


def write_scene(folder: Path, size: int, seed: int = 0) -> dict[str, str]:
    """Write a synth-world patch of ``size`` m at 1 m: imagery, 10 m DW (labels, probs), truth."""
    from autoseg import classes
    from autoseg.synth import rasters
    from autoseg.synth.world import World

    world = World.from_seed(seed)
    e0, n0 = world.origin
    half = size / 2
    fine = world.evaluate(Affine(1.0, 0, e0 - half, 0, -1.0, n0 + half), (size, size))
    n_c = int(np.ceil(size / 10)) * 3
    coarse = world.evaluate(Affine(10 / 3, 0, e0 - half, 0, -10 / 3, n0 + half), (n_c, n_c))
    label, prob, dw_t = rasters.dynamic_world(coarse, seed, (4.0, -3.0))
    crs = world.site.crs
    files = {
        "imagery": folder / "naip_1m.tif",
        "dw": folder / "dw_10m.tif",
        "dw_probs": folder / "dw_10m_probs.tif",
        "truth": folder / "truth_crf7_1m.tif",
    }
    rasters.write_geotiff(
        files["imagery"],
        rasters.naip(fine, seed),
        fine.transform,
        crs,
        None,
        ("red", "green", "blue", "nir"),
    )
    rasters.write_geotiff(files["dw"], label, dw_t, crs, 255, ("label",))
    rasters.write_geotiff(
        files["dw_probs"],
        np.concatenate([prob, label[None].astype(np.float32)]),
        dw_t,
        crs,
        np.nan,
        (*rasters.DW_BANDS, "label"),
    )
    rasters.write_geotiff(
        files["truth"],
        classes.map_labels(fine.dw, "dynamic-world", "crf7"),
        fine.transform,
        crs,
        255,
    )
    return {k: str(v) for k, v in files.items()}


def _hwm_kib() -> int:
    # VmHWM: this process's peak RSS (ru_maxrss would carry the parent's peak across exec)
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def _peak_worker(args: tuple[dict, int], queue: mp.Queue) -> None:
    files, side = args
    base = _hwm_kib()
    params = load_preset("rgbnir")
    inputs = RasterInputs(files["dw"], files["imagery"], bands=(1, 2, 3, 4))
    data = read_window(inputs, Window(0, 0, side, side))
    probs, _ = landcover_probabilities(data["landcover"], "dynamic-world", confidence=0.8)
    dense_crf(probs, data["image"], params)
    queue.put((base, _hwm_kib()))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=4096)
    ap.add_argument("--tile", type=int, default=1024)
    ap.add_argument("--overhead-size", type=int, default=2048)
    ap.add_argument("--skip-scaling", action="store_true")
    a = ap.parse_args()
    params = load_preset("rgbnir")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        t0 = time.perf_counter()
        files = write_scene(folder, max(a.size, a.overhead_size, 1024))
        side = max(a.size, a.overhead_size)
        print(f"scene {side} px written in {time.perf_counter() - t0:.1f} s")
        inputs = RasterInputs(files["dw"], files["imagery"], bands=(1, 2, 3, 4))

        # throughput: one single-threaded pass
        data = read_window(inputs, Window(0, 0, 1024, 1024))
        probs, _ = landcover_probabilities(data["landcover"], "dynamic-world", confidence=0.8)
        t0 = time.perf_counter()
        dense_crf(probs, data["image"], params)
        dt = time.perf_counter() - t0
        print(
            f"throughput (7 classes, 5 iterations, 4 bands, 1024x1024, 1 core): "
            f"{1024 * 1024 / dt / 1e6:.3f} Mpx/s/core ({dt:.2f} s)"
        )

        # peak memory of one worker on one default window
        halo = default_halo(params, a.tile)
        side = min(a.tile + 2 * halo, max(a.size, 1024))
        ctx = mp.get_context("spawn")
        q = ctx.Queue()
        proc = ctx.Process(target=_peak_worker, args=((files, side), q))
        proc.start()
        base, peak = q.get()
        proc.join()
        print(
            f"peak RSS of one worker, window {side}x{side} (tile {a.tile} + 2 x halo {halo}): "
            f"{peak / 1024:.0f} MiB (process before the CRF: {base / 1024:.0f} MiB)"
        )

        # scaling on size x size
        if not a.skip_scaling:
            sub = folder / f"imagery_{a.size}.tif"
            _crop(files["imagery"], sub, a.size)
            scaled = RasterInputs(files["dw"], str(sub), bands=(1, 2, 3, 4))
            for n in (1, 2):
                r = refine_raster(scaled, params, folder / f"out_{n}.tif", tile=a.tile, n_workers=n)
                print(
                    f"{a.size}x{a.size}, tile {a.tile}, halo {r.halo}, {r.tiles} tiles, "
                    f"{n} worker(s): {r.seconds:.1f} s "
                    f"({a.size * a.size / r.seconds / 1e6:.3f} Mpx/s)"
                )

        # tiling overhead versus one pass
        s = a.overhead_size
        sub = folder / f"imagery_{s}.tif"
        _crop(files["imagery"], sub, s)
        ov = RasterInputs(files["dw"], str(sub), bands=(1, 2, 3, 4))
        data = read_window(ov, Window(0, 0, s, s))
        probs, valid = landcover_probabilities(data["landcover"], "dynamic-world", confidence=0.8)
        t0 = time.perf_counter()
        q_one = dense_crf(probs, data["image"], params)
        one = time.perf_counter() - t0
        r = refine_raster(ov, params, folder / "tiled.tif", tile=a.tile, n_workers=1)
        import rasterio

        with rasterio.open(r.path) as src:
            tiled = src.read(1)
        from autoseg.crf.dense import labels_from_marginals

        differ = float(np.mean(labels_from_marginals(q_one, valid) != tiled))
        print(
            f"tiling overhead {s}x{s}: one pass {one:.1f} s, tiled (tile {a.tile}, halo "
            f"{r.halo}, {r.tiles} tiles, 1 worker) {r.seconds:.1f} s -> x{r.seconds / one:.2f}; "
            f"labels differ on {100 * differ:.3f}% of pixels"
        )


def _crop(src_path: str, dst_path: Path, size: int) -> None:
    import rasterio
    from rasterio.windows import Window as RioWindow

    with rasterio.open(src_path) as src:
        prof = src.profile.copy()
        w = RioWindow(0, 0, size, size)
        prof.update(width=size, height=size, transform=src.window_transform(w))
        with rasterio.open(dst_path, "w", **prof) as dst:
            dst.write(src.read(window=w))


if __name__ == "__main__":
    main()
