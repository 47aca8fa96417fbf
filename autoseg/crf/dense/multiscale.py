"""Mean field on a coarser grid: the dense CRF at ``1 / downsample`` resolution, labels at full.

The frame refiner's cost is the permutohedral lattice: building it and filtering through it once
per mean-field iteration, both linear in the number of pixels. On a grid ``f`` times coarser in
each direction (``f x f`` block means of the probabilities and the imagery, position bandwidths
divided by ``f``, the band bandwidths and weights unchanged: with symmetric normalisation a
message is a kernel-weighted *average* of the neighbours' marginals, so it does not depend on how
many pixels a kernel covers) the same kernels cost about ``f^2`` less. The coarse marginals ``Q``
are upsampled bilinearly (pixel centres aligned, ``upsample="bilinear"``, the default), or, with
``upsample="unary"``, the fine prior is put back after the upsampling::

    log Q_full = log up(Q_coarse) + log p_full - log up(p_coarse)   (then renormalised)

i.e. the coarse grid supplies the pairwise message and the full-resolution prior keeps its own
detail. Labels are the arg-max at full resolution either way. On the generated campaigns
(docs/crf.md) ``unary`` agrees slightly more often with the full-resolution CRF but scores a
little lower mIoU than ``bilinear``.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from autoseg.crf.dense.params import CRFParams

_TINY = np.float32(1e-12)


def block_mean(a: np.ndarray, f: int) -> np.ndarray:
    """Means of ``f x f`` blocks over the last two axes (edges padded by replication)."""
    x = np.asarray(a, dtype=np.float32)
    h, w = x.shape[-2:]
    hc, wc = -(-h // f), -(-w // f)
    if (hc * f, wc * f) != (h, w):
        pad = [(0, 0)] * (x.ndim - 2) + [(0, hc * f - h), (0, wc * f - w)]
        x = np.pad(x, pad, mode="edge")
    out = np.zeros((*x.shape[:-2], hc, wc), dtype=np.float32)
    for i in range(f):  # f^2 strided sums: ~7x faster than a reshaped mean over two axes
        for j in range(f):
            out += x[..., i::f, j::f]
    out *= np.float32(1.0 / (f * f))
    return out


def upsample_bilinear(a: np.ndarray, f: int, shape: tuple[int, int]) -> np.ndarray:
    """``(C, Hc, Wc)`` -> ``(C, H, W)``: bilinear, pixel centres aligned, cropped to ``shape``."""
    c, hc, wc = a.shape
    out = np.empty((c, *shape), dtype=np.float32)
    for k in range(c):
        up = cv2.resize(
            np.ascontiguousarray(a[k], dtype=np.float32),
            (wc * f, hc * f),
            interpolation=cv2.INTER_LINEAR,
        )
        out[k] = up[: shape[0], : shape[1]]
    return out


def coarse_params(params: CRFParams) -> CRFParams:
    """``params`` on the ``1 / downsample`` grid: position bandwidths divided, the rest kept."""
    f = params.downsample
    return params.with_values(
        theta_alpha=params.theta_alpha / f, theta_gamma=params.theta_gamma / f, downsample=1
    )


def coarse_dense_crf(
    solve: Callable[..., np.ndarray],
    probs: np.ndarray,
    image: np.ndarray | None,
    params: CRFParams,
    *,
    height: np.ndarray | None,
    origin: tuple[int, int],
    eps: float,
) -> np.ndarray:
    """Full-resolution marginals ``(C, H, W)`` from mean field on the coarse grid.

    ``solve`` is the full-resolution solver (:func:`autoseg.crf.dense.dense_crf`), called on the
    coarse arrays with :func:`coarse_params`. ``origin`` must be a multiple of ``downsample`` so
    that tiles of one raster share one coarse lattice.
    """
    f = params.downsample
    if origin[0] % f or origin[1] % f:
        raise ValueError(
            f"origin {origin} must be a multiple of downsample={f} (tile offsets on the coarse grid)"
        )
    h, w = probs.shape[1:]
    pc = block_mean(probs, f)
    q = solve(
        pc,
        None if image is None else block_mean(image, f),
        coarse_params(params),
        height=None if height is None else block_mean(height, f),
        origin=(origin[0] // f, origin[1] // f),
        eps=eps,
    )
    q_up = upsample_bilinear(q, f, (h, w))
    if params.upsample != "unary":
        return q_up
    p = np.asarray(probs, dtype=np.float32)
    q_up *= (p + _TINY) / (upsample_bilinear(pc, f, (h, w)) + _TINY)
    q_up /= q_up.sum(axis=0, keepdims=True)
    return q_up
