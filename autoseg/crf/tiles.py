"""Refining large rasters: overlapping tiles on a Dask cluster, blended, written as a COG.

A 10 km x 10 km area at 1 m is 10^8 pixels, far more than one dense CRF can hold. The raster is cut
into **core tiles** of ``tile x tile`` pixels; each is refined inside a **window** that adds a halo
of ``halo`` pixels on every side (clipped at the raster edge). Neighbouring windows therefore
overlap over a band ``2 * halo`` wide centred on the shared core edge. In that band the CRF
marginals ``Q`` of the windows are **blended** with linear cross-fade weights (a window's weight
falls from 1 to ~0 over the last ``2 * halo`` pixels towards each edge it shares with a
neighbour), so the pixels near a window's truncated edge, where the CRF saw only part of the
scene, count least; the blended ``Q`` is then arg-maxed.

Because the CRF's position features are global pixel coordinates (see :mod:`autoseg.crf.dense`), a
window splats onto the same permutohedral lattice as the whole raster would: a wide enough halo
makes the tiled result equal to the untiled one except for a tiny fraction of pixels (measured
in ``tests/crf/test_tiles.py`` and by ``bench/bench_crf.py``). The default halo is
``ceil(max(theta_alpha, theta_gamma))`` pixels, capped at ``tile // 2`` (docs/crf.md gives the
measured disagreement for other halos).

Each task reads **its own window** from the input files (imagery read directly; land cover and the
optional height warped on the fly onto the imagery grid with a ``WarpedVRT``: nearest for labels,
bilinear for probabilities and height), so a worker holds one window at a time and nothing is
shipped to it but a few numbers. The client keeps only the accumulators of core tiles still
waiting for a neighbour (tasks are submitted in row-major order with a bounded number in flight)
and writes every finished core tile straight into a tiled GeoTIFF; GDAL's COG driver then copies
it, with overviews, into the output COG (a streaming copy; neither step holds the raster).

The work runs on a ``distributed`` cluster: a :class:`distributed.LocalCluster` by default, or the
existing cluster at ``scheduler`` (an address such as ``tcp://10.0.0.5:8786``), or a given
``Client``; the code path is the same.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from autoseg.classes import IGNORE, scheme
from autoseg.crf.dense import CRF_SCHEME, CRFParams, dense_crf, landcover_probabilities


@dataclass(frozen=True)
class Window:
    """A rectangle of the raster: ``(row, col)`` of its top-left pixel and its size."""

    row: int
    col: int
    height: int
    width: int

    @property
    def slices(self) -> tuple[slice, slice]:
        """Row and column slices of this window in the raster."""
        return slice(self.row, self.row + self.height), slice(self.col, self.col + self.width)

    def intersect(self, other: Window) -> Window | None:
        """The overlap of two windows, or ``None``."""
        r0, c0 = max(self.row, other.row), max(self.col, other.col)
        r1 = min(self.row + self.height, other.row + other.height)
        c1 = min(self.col + self.width, other.col + other.width)
        if r1 <= r0 or c1 <= c0:
            return None
        return Window(r0, c0, r1 - r0, c1 - c0)

    def relative(self, inner: Window) -> tuple[slice, slice]:
        """Slices of ``inner`` (inside this window) in this window's own array."""
        return (
            slice(inner.row - self.row, inner.row - self.row + inner.height),
            slice(inner.col - self.col, inner.col - self.col + inner.width),
        )


@dataclass(frozen=True)
class Tile:
    """One unit of work: a core tile, its window (core + halo) and its blend weights' shape."""

    index: tuple[int, int]
    core: Window
    window: Window
    # whether the window shares its top, bottom, left, right edge with a neighbour
    shared: tuple[bool, bool, bool, bool]


def default_halo(params: CRFParams, tile: int) -> int:
    """``ceil(max(theta_alpha, theta_gamma))``, capped at ``tile // 2``."""
    return int(min(math.ceil(params.reach), tile // 2))


def plan_tiles(shape: tuple[int, int], tile: int, halo: int) -> list[Tile]:
    """Cut a raster of ``shape`` into core tiles of ``tile`` pixels with windows of ``halo``.

    Raises:
        ValueError: if ``halo`` exceeds ``tile // 2`` (windows would reach past their neighbours'
            cores, which the blending does not handle) or sizes are not positive.
    """
    rows, cols = shape
    if tile < 16 or halo < 0:
        raise ValueError(f"tile must be >= 16 pixels and halo >= 0; got tile={tile}, halo={halo}")
    if halo > tile // 2:
        raise ValueError(
            f"halo {halo} exceeds tile // 2 = {tile // 2}: use larger tiles (tile >= 2 * halo)"
        )
    n_r, n_c = math.ceil(rows / tile), math.ceil(cols / tile)
    tiles = []
    for i in range(n_r):
        for j in range(n_c):
            core = Window(
                i * tile, j * tile, min(tile, rows - i * tile), min(tile, cols - j * tile)
            )
            r0, c0 = max(0, core.row - halo), max(0, core.col - halo)
            r1 = min(rows, core.row + core.height + halo)
            c1 = min(cols, core.col + core.width + halo)
            tiles.append(
                Tile(
                    (i, j),
                    core,
                    Window(r0, c0, r1 - r0, c1 - c0),
                    (i > 0, i < n_r - 1, j > 0, j < n_c - 1),
                )
            )
    return tiles


def _ramp(n: int, halo: int, start: bool, end: bool) -> np.ndarray:
    w = np.ones(n, dtype=np.float32)
    if halo <= 0:
        return w
    ramp = np.minimum(1.0, (np.arange(n, dtype=np.float32) + 0.5) / (2 * halo))
    if start:
        w = np.minimum(w, ramp)
    if end:
        w = np.minimum(w, ramp[::-1])
    return w


def blend_weights(tile: Tile, halo: int) -> np.ndarray:
    """Cross-fade weights ``(height, width)`` of a tile's window (see module docstring)."""
    top, bottom, left, right = tile.shared
    wr = _ramp(tile.window.height, halo, top, bottom)
    wc = _ramp(tile.window.width, halo, left, right)
    return wr[:, None] * wc[None, :]


# --------------------------------------------------------------------------------- the inputs


@dataclass(frozen=True)
class RasterInputs:
    """Paths and reading options of one refinement; what a worker needs to read any window.

    Attributes:
        landcover: land cover GeoTIFF, any CRS and resolution: one label band of
            ``src_scheme``, or labels plus one probability band per class (the label band is the
            one whose description is ``label``, else band 1; the others are the probabilities
            in class-id order).
        imagery: the conditioning imagery GeoTIFF; its grid is the output grid.
        bands: 1-based imagery band indexes to use, in the preset's band order.
        src_scheme: class scheme of the land cover.
        confidence: probability of the stated class for label-only land cover.
        height: optional height-above-ground raster (DSM - DEM, metres), any grid.
        image_scale: factor applied to imagery values (presets assume 8-bit DN, 0-255).
        landcover_nodata: land cover value meaning no data (the file's own nodata if ``None``).
    """

    landcover: str
    imagery: str
    bands: tuple[int, ...]
    src_scheme: str = "dynamic-world"
    confidence: float = 0.8
    height: str | None = None
    image_scale: float = 1.0
    landcover_nodata: int | None = None
    options: dict = field(default_factory=dict, compare=False, hash=False)


def _grid(path: str) -> tuple[object, object, int, int]:
    import rasterio

    with rasterio.open(path) as src:
        return src.crs, src.transform, src.height, src.width


def read_window(inputs: RasterInputs, window: Window) -> dict[str, np.ndarray | None]:
    """Read one window of every input on the imagery grid.

    Returns:
        ``{"landcover": (bands, h, w), "image": (B, h, w) float32, "height": (h, w) | None,
        "nodata": int}``.
    """
    import rasterio
    from rasterio.enums import Resampling
    from rasterio.vrt import WarpedVRT
    from rasterio.windows import Window as RioWindow

    rw = RioWindow(window.col, window.row, window.width, window.height)
    with rasterio.open(inputs.imagery) as img:
        image = img.read(list(inputs.bands), window=rw, out_dtype="float32", masked=False)
        crs, transform, height, width = img.crs, img.transform, img.height, img.width
    if inputs.image_scale != 1.0:
        image *= np.float32(inputs.image_scale)
    grid = {"crs": crs, "transform": transform, "height": height, "width": width}
    with rasterio.open(inputs.landcover) as lc:
        file_nodata = lc.nodata
        nodata = inputs.landcover_nodata
        if nodata is None:
            nodata = IGNORE if file_nodata is None or np.isnan(file_nodata) else int(file_nodata)
        vrt_nodata = nodata if file_nodata is None or not np.isnan(file_nodata) else np.nan
        # the label band: the one described "label" (Dynamic World exports put it last), else 1
        desc = [d or "" for d in lc.descriptions]
        label_band = desc.index("label") + 1 if "label" in desc else 1
        prob_bands = [b for b in range(1, lc.count + 1) if b != label_band]
        with WarpedVRT(lc, resampling=Resampling.nearest, nodata=vrt_nodata, **grid) as vrt:
            labels = vrt.read(label_band, window=rw, out_dtype="float32")
        labels = np.where(np.isfinite(labels), labels, nodata)
        bands = [labels[None]]
        if prob_bands:
            with WarpedVRT(lc, resampling=Resampling.bilinear, nodata=vrt_nodata, **grid) as vrt:
                bands.append(vrt.read(prob_bands, window=rw, out_dtype="float32"))
    landcover = np.concatenate(bands) if len(bands) > 1 else labels[None]
    h = None
    if inputs.height is not None:
        with (
            rasterio.open(inputs.height) as hs,
            WarpedVRT(
                hs, resampling=Resampling.bilinear, nodata=np.nan, dtype="float32", **grid
            ) as vrt,
        ):
            h = vrt.read(1, window=rw, out_dtype="float32")
    return {"landcover": landcover, "image": image, "height": h, "nodata": nodata}


def refine_window(
    inputs: RasterInputs, params: CRFParams, tile: Tile, halo: int
) -> tuple[Tile, np.ndarray, np.ndarray, np.ndarray]:
    """Refine one tile's window (runs on a worker).

    Returns:
        ``(tile, weighted_q, weights, valid)``: ``Q * w`` float32 ``(C, h, w)``, the weights
        ``(h, w)`` and the land cover's valid mask ``(h, w)`` over the window.
    """
    data = read_window(inputs, tile.window)
    probs, valid = landcover_probabilities(
        data["landcover"], inputs.src_scheme, confidence=inputs.confidence, nodata=data["nodata"]
    )
    q = dense_crf(
        probs,
        data["image"],
        params,
        height=data["height"],
        origin=(tile.window.row, tile.window.col),
    )
    w = blend_weights(tile, halo)
    q *= w[None]
    return tile, q, w, valid


# ---------------------------------------------------------------------------------- the cluster


@contextmanager
def dask_client(
    client: object | None = None,
    scheduler: str | None = None,
    n_workers: int | None = None,
    memory_limit: str | None = "auto",
    processes: bool = True,
) -> Iterator[object]:
    """A ``distributed.Client``: the one given, one connected to ``scheduler``, or a local one.

    A local cluster has ``n_workers`` single-threaded workers (default: the CPU count; pydensecrf
    holds the GIL, so parallelism comes from processes) and is closed on exit; a given client or
    a remote cluster is left running.
    """
    from distributed import Client, LocalCluster

    if client is not None:
        yield client
        return
    if scheduler:
        c = Client(scheduler)
        try:
            yield c
        finally:
            c.close()
        return
    n = n_workers or os.cpu_count() or 1
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=processes,
        memory_limit=memory_limit,
        dashboard_address=None,
    )
    c = Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


@dataclass
class RefineResult:
    """What :func:`refine_raster` did."""

    path: Path
    shape: tuple[int, int]
    tiles: int
    halo: int
    tile: int
    seconds: float
    workers: int
    class_counts: dict[str, int]


def _block_size(tile: int) -> int:
    for b in (512, 256, 128, 64, 32, 16):
        if tile % b == 0:
            return b
    raise ValueError(f"tile ({tile}) must be a multiple of 16 so that tiles align with COG blocks")


def refine_raster(
    inputs: RasterInputs,
    params: CRFParams,
    out_path: str | Path,
    *,
    tile: int = 1024,
    halo: int | None = None,
    client: object | None = None,
    scheduler: str | None = None,
    n_workers: int | None = None,
    memory_limit: str | None = "auto",
    processes: bool = True,
    max_in_flight: int | None = None,
) -> RefineResult:
    """Refine a land cover raster on imagery, tile by tile on Dask, into a COG.

    Args:
        inputs: the input rasters and reading options.
        params: CRF parameters (``params.num_bands`` must equal ``len(inputs.bands)``).
        out_path: the output COG: uint8 ids of the ``crf7`` scheme, nodata 255, on the imagery
            grid.
        tile: core tile side in pixels (a multiple of 16).
        halo: halo in pixels (default :func:`default_halo`).
        client: an existing ``distributed.Client`` to use.
        scheduler: address of an existing Dask scheduler to connect to.
        n_workers: workers of the local cluster (when neither ``client`` nor ``scheduler``).
        memory_limit: per-worker memory limit of the local cluster.
        processes: local cluster with worker processes (threads if False; for tests).
        max_in_flight: windows submitted but not yet collected (default 2 x workers + 1); bounds
            the client's memory.

    Returns:
        A :class:`RefineResult`.
    """
    import rasterio
    from rasterio.shutil import copy as rio_copy
    from rasterio.windows import Window as RioWindow

    if len(inputs.bands) != params.num_bands:
        raise ValueError(
            f"preset {params.name!r} expects {params.num_bands} imagery bands "
            f"{list(params.bands)}; {len(inputs.bands)} band indexes were given"
        )
    for label, p in (
        ("land cover", inputs.landcover),
        ("imagery", inputs.imagery),
        ("height", inputs.height),
    ):
        if p is not None and not Path(p).exists():
            raise FileNotFoundError(f"{label} raster {p} does not exist")
    crs, transform, rows, cols = _grid(inputs.imagery)
    with rasterio.open(inputs.imagery) as img:
        if max(inputs.bands) > img.count or min(inputs.bands) < 1:
            raise ValueError(
                f"imagery {inputs.imagery} has {img.count} bands; band indexes "
                f"{list(inputs.bands)} are out of range (1-based)"
            )
    halo = default_halo(params, tile) if halo is None else int(halo)
    tiles = plan_tiles((rows, cols), tile, halo)
    block = _block_size(tile)
    classes = scheme(CRF_SCHEME)
    ids = np.asarray(classes.ids, dtype=np.uint8)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    # contributors of each core: the windows that overlap it
    cores = {t.index: t.core for t in tiles}
    need: dict[tuple[int, int], int] = {}
    for t in tiles:
        for idx, core in cores.items():
            if (
                abs(idx[0] - t.index[0]) <= 1
                and abs(idx[1] - t.index[1]) <= 1
                and t.window.intersect(core) is not None
            ):
                need[idx] = need.get(idx, 0) + 1
    acc: dict[tuple[int, int], list] = {}
    counts = np.zeros(len(ids), dtype=np.int64)

    with tempfile.TemporaryDirectory(dir=out_path.parent, prefix=".crf-") as tmp:
        tmp_tif = Path(tmp) / "refined.tif"
        profile = {
            "driver": "GTiff",
            "width": cols,
            "height": rows,
            "count": 1,
            "dtype": "uint8",
            "crs": crs,
            "transform": transform,
            "nodata": IGNORE,
            "tiled": True,
            "blockxsize": block,
            "blockysize": block,
            "compress": "deflate",
            "BIGTIFF": "IF_SAFER",
        }
        with (
            rasterio.open(tmp_tif, "w", **profile) as dst,
            dask_client(client, scheduler, n_workers, memory_limit, processes) as cl,
        ):
            dst.write_colormap(
                1, {cid: (*col, 255) for cid, col in zip(classes.ids, classes.colors, strict=True)}
            )
            n_workers_used = len(cl.scheduler_info()["workers"])  # type: ignore[attr-defined]
            limit = max_in_flight or (2 * max(1, n_workers_used) + 1)
            from distributed import as_completed

            p_fut = cl.scatter(params, broadcast=True)  # type: ignore[attr-defined]
            i_fut = cl.scatter(inputs, broadcast=True)  # type: ignore[attr-defined]
            pending = iter(tiles)
            futures = as_completed()
            for t in pending:
                futures.add(cl.submit(refine_window, i_fut, p_fut, t, halo, pure=False))
                if futures.count() >= limit:
                    break

            def finish(idx: tuple[int, int]) -> None:
                q_sum, w_sum, valid = acc.pop(idx)
                labels = ids[np.argmax(q_sum / np.maximum(w_sum, 1e-12)[None], axis=0)]
                labels = np.where(valid, labels, np.uint8(IGNORE)).astype(np.uint8)
                counts[:] += np.bincount(np.searchsorted(ids, labels[valid]), minlength=len(ids))
                core = cores[idx]
                dst.write(labels, 1, window=RioWindow(core.col, core.row, core.width, core.height))

            for fut in futures:
                t, q, w, valid = fut.result()
                fut.release()
                for idx, core in cores.items():
                    if abs(idx[0] - t.index[0]) > 1 or abs(idx[1] - t.index[1]) > 1:
                        continue
                    part = t.window.intersect(core)
                    if part is None:
                        continue
                    src_sl = t.window.relative(part)
                    dst_sl = core.relative(part)
                    if idx not in acc:
                        acc[idx] = [
                            np.zeros((len(ids), core.height, core.width), np.float32),
                            np.zeros((core.height, core.width), np.float32),
                            np.zeros((core.height, core.width), bool),
                        ]
                    a = acc[idx]
                    a[0][(slice(None), *dst_sl)] += q[(slice(None), *src_sl)]
                    a[1][dst_sl] += w[src_sl]
                    if idx == t.index:
                        a[2][dst_sl] = valid[src_sl]
                    need[idx] -= 1
                    if need[idx] == 0:
                        finish(idx)
                del q, w, valid
                nxt = next(pending, None)
                if nxt is not None:
                    futures.add(cl.submit(refine_window, i_fut, p_fut, nxt, halo, pure=False))
            if acc:
                raise RuntimeError(f"internal error: core tiles {sorted(acc)} never completed")
        rio_copy(
            str(tmp_tif),
            str(out_path),
            driver="COG",
            COMPRESS="DEFLATE",
            BLOCKSIZE=str(block),
            OVERVIEW_RESAMPLING="MODE",
            BIGTIFF="IF_SAFER",
        )
    return RefineResult(
        path=out_path,
        shape=(rows, cols),
        tiles=len(tiles),
        halo=halo,
        tile=tile,
        seconds=time.perf_counter() - t0,
        workers=n_workers_used,
        class_counts={n: int(c) for n, c in zip(classes.names, counts, strict=True)},
    )


# ------------------------------------------------------------------------------------ the cache


def _file_stamp(path: str | None) -> list:
    """Identity of an input file: resolved path, size, modification time (ns)."""
    if path is None:
        return [None]
    st = os.stat(path)
    return [str(Path(path).resolve()), st.st_size, int(st.st_mtime_ns)]


#: Preset keys that do not change a refinement's result (left out of its cache key).
_DESCRIPTIVE = ("name", "description", "source", "objective", "band_units", "refiner")


def refine_cache_key(inputs: RasterInputs, params: CRFParams, tile: int, halo: int | None) -> str:
    """A stable key of one refinement: the inputs' identity, the parameters and the tiling.

    The inputs are identified like acquisition's cache does (path, size, modification time), so
    a rewritten file gets a new key; descriptive preset keys (name, description, source, units)
    are left out, so renaming a preset does not invalidate its results.
    """
    import hashlib
    import json
    from dataclasses import asdict

    d = asdict(inputs)
    d.pop("options", None)
    d["landcover"] = _file_stamp(inputs.landcover)
    d["imagery"] = _file_stamp(inputs.imagery)
    d["height"] = _file_stamp(inputs.height)
    p = params.to_dict()
    blob = json.dumps(
        {
            "inputs": d,
            "params": {k: p[k] for k in sorted(p) if k not in _DESCRIPTIVE},
            "tile": tile,
            "halo": halo,
        },
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def cached_refined_path(
    cache_dir: str | Path, inputs: RasterInputs, params: CRFParams, tile: int, halo: int | None
) -> Path:
    """Where :func:`refine_raster_cached` keeps a refinement (``landcover-crf-<key>.tif``)."""
    return Path(cache_dir) / f"landcover-crf-{refine_cache_key(inputs, params, tile, halo)}.tif"


def refine_raster_cached(
    inputs: RasterInputs,
    params: CRFParams,
    cache_dir: str | Path,
    *,
    tile: int = 1024,
    halo: int | None = None,
    **kwargs: object,
) -> tuple[Path, RefineResult | None]:
    """:func:`refine_raster` behind an on-disk cache keyed by :func:`refine_cache_key`.

    The COG is written under a temporary name and renamed, so a cached file is always complete.

    Returns:
        ``(path, result)``: ``result`` is ``None`` when the cached COG was reused.
    """
    path = cached_refined_path(cache_dir, inputs, params, tile, halo)
    if path.exists():
        return path, None
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.tif")
    try:
        res = refine_raster(inputs, params, tmp, tile=tile, halo=halo, **kwargs)  # type: ignore[arg-type]
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    res.path = path
    return path, res
