"""Coarser copies of a raster: land cover by mode (majority), elevation by mean (pure arrays).

The ``resolution`` experiment resamples the finest land cover a campaign has to 10 / 5 / 2 / 1 m
by :func:`block_mode`; the ``elevation`` experiment averages a DEM to 10 / 30 m with
:func:`block_mean` (an integer factor) or :func:`average_to` (any factor, GDAL's area-weighted
average). Blocks are anchored on multiples of the target resolution (:func:`aligned_padding`), so
the coarse raster lies on the grid the terrain preparer snaps to and is read back without a shift.
"""

from __future__ import annotations

import math

import numpy as np
from affine import Affine


def block_mode(classes: np.ndarray, factor: int, nodata: int = 255) -> np.ndarray:
    """The majority class of every ``factor x factor`` block of ``classes`` (2-D, integers).

    ``nodata`` pixels do not vote; a block with no valid pixel is ``nodata``; a tie goes to the
    smallest class id. The array is padded with ``nodata`` to a multiple of ``factor``.
    """
    if factor < 1:
        raise ValueError("factor must be at least 1")
    a = np.asarray(classes)
    if a.ndim != 2:
        raise ValueError(f"block_mode takes a 2-D array, got {a.shape}")
    if factor == 1:
        return a.copy()
    rows, cols = -(-a.shape[0] // factor), -(-a.shape[1] // factor)
    padded = np.full((rows * factor, cols * factor), nodata, dtype=a.dtype)
    padded[: a.shape[0], : a.shape[1]] = a
    blocks = (
        padded.reshape(rows, factor, cols, factor)
        .transpose(0, 2, 1, 3)
        .reshape(rows, cols, factor * factor)
    )
    values = [int(v) for v in np.unique(a) if int(v) != nodata]
    out = np.full((rows, cols), nodata, dtype=a.dtype)
    best = np.zeros((rows, cols), dtype=np.int64)
    for v in values:  # ascending: a later class wins only with strictly more votes
        count = (blocks == v).sum(axis=2)
        win = count > best
        out[win] = v
        best[win] = count[win]
    return out


def block_mean(values: np.ndarray, factor: int) -> np.ndarray:
    """The mean of the finite pixels of every ``factor x factor`` block (NaN where none is)."""
    if factor < 1:
        raise ValueError("factor must be at least 1")
    a = np.asarray(values, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"block_mean takes a 2-D array, got {a.shape}")
    rows, cols = -(-a.shape[0] // factor), -(-a.shape[1] // factor)
    padded = np.full((rows * factor, cols * factor), np.nan)
    padded[: a.shape[0], : a.shape[1]] = a
    blocks = padded.reshape(rows, factor, cols, factor)
    finite = np.isfinite(blocks)
    total = np.where(finite, blocks, 0.0).sum(axis=(1, 3))
    count = finite.sum(axis=(1, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def integer_factor(fine_m: float, coarse_m: float) -> int | None:
    """``coarse_m / fine_m`` when it is a whole number (within 1e-6), else ``None``."""
    ratio = coarse_m / fine_m
    return int(round(ratio)) if abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1 else None


def aligned_padding(transform: Affine, factor: int) -> tuple[int, int, Affine]:
    """Fine pixels to pad at the top and left so blocks start on multiples of the coarse size.

    Returns ``(pad_rows, pad_cols, coarse_transform)`` for a north-up ``transform``.
    """
    res = transform.a * factor
    x0 = math.floor(transform.c / res + 1e-9) * res
    y0 = math.ceil(transform.f / res - 1e-9) * res
    pad_cols = int(round((transform.c - x0) / transform.a))
    pad_rows = int(round((y0 - transform.f) / -transform.e))
    return pad_rows, pad_cols, Affine(res, 0.0, x0, 0.0, -res, y0)


def coarsen(
    data: np.ndarray, transform: Affine, resolution_m: float, how: str, nodata: float = 255
) -> tuple[np.ndarray, Affine]:
    """``data`` (2-D, north-up) at ``resolution_m`` by ``how`` (``mode`` or ``mean``), aligned.

    ``resolution_m`` must be a whole multiple of the pixel size (:func:`integer_factor`); use
    :func:`average_to` for a mean at any resolution.
    """
    factor = integer_factor(abs(transform.a), resolution_m)
    if factor is None:
        raise ValueError(
            f"{resolution_m} m is not a whole multiple of the {abs(transform.a):g} m pixels"
        )
    pad_rows, pad_cols, coarse = aligned_padding(transform, factor)
    fill = nodata if how == "mode" else np.nan
    dtype = data.dtype if how == "mode" else np.float64
    padded = np.full((data.shape[0] + pad_rows, data.shape[1] + pad_cols), fill, dtype=dtype)
    padded[pad_rows:, pad_cols:] = data
    if how == "mode":
        return block_mode(padded, factor, int(nodata)), coarse
    if how == "mean":
        return block_mean(padded, factor), coarse
    raise ValueError(f"how must be 'mode' or 'mean', not {how!r}")


def average_to(
    data: np.ndarray, transform: Affine, crs: str, resolution_m: float
) -> tuple[np.ndarray, Affine]:
    """The area-weighted mean of ``data`` (NaN = no data) on an aligned ``resolution_m`` grid.

    An integer factor is :func:`coarsen`'s exact block mean; any other factor is GDAL's
    ``average`` resampling (each coarse pixel the mean of the fine pixels it covers).
    """
    if integer_factor(abs(transform.a), resolution_m) is not None:
        return coarsen(data, transform, resolution_m, "mean")
    from rasterio.warp import Resampling, reproject

    res = resolution_m
    x0 = math.floor(transform.c / res) * res
    y0 = math.ceil(transform.f / res) * res
    x1 = math.ceil((transform.c + data.shape[1] * transform.a) / res) * res
    y1 = math.floor((transform.f + data.shape[0] * transform.e) / res) * res
    dst_t = Affine(res, 0.0, x0, 0.0, -res, y0)
    dst = np.full((int(round((y0 - y1) / res)), int(round((x1 - x0) / res))), np.nan)
    reproject(
        np.asarray(data, dtype=np.float64), dst, src_transform=transform, src_crs=crs,
        dst_transform=dst_t, dst_crs=crs, resampling=Resampling.average,
        src_nodata=np.nan, dst_nodata=np.nan,
    )  # fmt: skip
    return dst, dst_t
