"""Inference: the pairwise features, mean field with pydensecrf, and labels from the marginals."""

from __future__ import annotations

import numpy as np

from autoseg.classes import IGNORE, scheme
from autoseg.crf.dense.multiscale import coarse_dense_crf
from autoseg.crf.dense.params import CRF_SCHEME, CRFParams
from autoseg.crf.dense.unary import DEFAULT_EPS, landcover_probabilities, unary_from_probabilities


def _check_inputs(
    probs: np.ndarray, image: np.ndarray | None, params: CRFParams, height: np.ndarray | None
) -> tuple[int, int]:
    if probs.ndim != 3:
        raise ValueError(f"probabilities must be (C, H, W); got shape {probs.shape}")
    _, h, w = probs.shape
    if image is None:
        if params.num_bands:
            raise ValueError(
                f"preset {params.name!r} conditions on {params.num_bands} imagery bands but no "
                "imagery was given"
            )
    else:
        if image.ndim != 3 or image.shape[1:] != (h, w):
            raise ValueError(
                f"imagery must be (bands, H, W) = (*, {h}, {w}) on the land cover grid; got "
                f"{image.shape}"
            )
        if image.shape[0] != params.num_bands:
            raise ValueError(
                f"preset {params.name!r} has {params.num_bands} theta_beta values "
                f"({list(params.bands)}) but the imagery has {image.shape[0]} bands; select the "
                "bands the preset names or use a preset for these bands"
            )
    if params.theta_height is not None:
        if height is None:
            raise ValueError(
                f"preset {params.name!r} uses a height feature (theta_height) but no "
                "height (DSM - DEM) raster was given"
            )
        if height.shape != (h, w):
            raise ValueError(f"height must be (H, W) = ({h}, {w}); got {height.shape}")
    return h, w


def pairwise_features(
    shape: tuple[int, int],
    params: CRFParams,
    image: np.ndarray | None = None,
    height: np.ndarray | None = None,
    origin: tuple[int, int] = (0, 0),
) -> tuple[np.ndarray, np.ndarray]:
    """The scaled features of the two kernels, each float32 ``(D, H*W)``.

    Bilateral: ``(row, col) / theta_alpha``, ``band_b / theta_beta[b]`` and optionally
    ``height / theta_height``. Gaussian: ``(row, col) / theta_gamma``. Rows and columns are global
    (``origin`` added). Non-finite imagery or height values are set to 0 (callers mask them).
    """
    h, w = shape
    rows = np.arange(h, dtype=np.float64) + origin[0]
    cols = np.arange(w, dtype=np.float64) + origin[1]
    rr = np.repeat(rows, w)
    cc = np.tile(cols, h)
    n_bil = 2 + params.num_bands + (params.theta_height is not None)
    bil = np.empty((n_bil, h * w), dtype=np.float32)
    bil[0] = rr / params.theta_alpha
    bil[1] = cc / params.theta_alpha
    if params.num_bands:
        assert image is not None
        img = np.nan_to_num(np.asarray(image, dtype=np.float32).reshape(params.num_bands, -1))
        bil[2 : 2 + params.num_bands] = img / np.asarray(params.theta_beta, np.float32)[:, None]
    if params.theta_height is not None:
        assert height is not None
        bil[-1] = np.nan_to_num(np.asarray(height, np.float32).ravel()) / params.theta_height
    gau = np.empty((2, h * w), dtype=np.float32)
    gau[0] = rr / params.theta_gamma
    gau[1] = cc / params.theta_gamma
    return bil, gau


def dense_crf(
    probs: np.ndarray,
    image: np.ndarray | None,
    params: CRFParams,
    *,
    height: np.ndarray | None = None,
    origin: tuple[int, int] = (0, 0),
    eps: float = DEFAULT_EPS,
) -> np.ndarray:
    """Mean-field inference of the dense CRF.

    Args:
        probs: float ``(C, H, W)`` prior class probabilities (the unary is their negative log).
        image: ``(bands, H, W)`` conditioning imagery on the same grid (``params.num_bands``
            bands, in the preset's units), or ``None`` for a preset without bands.
        params: kernel weights and bandwidths.
        height: optional ``(H, W)`` height above ground (DSM - DEM), metres.
        origin: global ``(row, col)`` of pixel ``(0, 0)`` (tiles pass their offset).
        eps: added inside the log of the unary.

    Returns:
        float32 ``(C, H, W)`` marginals ``Q`` (sum to 1 over classes). With
        ``params.downsample > 1`` mean field runs on the coarser grid and ``Q`` is brought back
        to full resolution (:mod:`autoseg.crf.dense.multiscale`).
    """
    import pydensecrf.densecrf as dcrf

    h, w = _check_inputs(probs, image, params, height)
    if params.downsample > 1:
        return coarse_dense_crf(
            dense_crf, probs, image, params, height=height, origin=origin, eps=eps
        )
    c = probs.shape[0]
    crf = dcrf.DenseCRF(h * w, c)
    crf.setUnaryEnergy(unary_from_probabilities(probs, eps))
    bil, gau = pairwise_features((h, w), params, image, height, origin)
    if params.w1 > 0:
        crf.addPairwiseEnergy(
            bil,
            compat=float(params.w1),
            kernel=dcrf.DIAG_KERNEL,
            normalization=dcrf.NORMALIZE_SYMMETRIC,
        )
    if params.w2 > 0:
        crf.addPairwiseEnergy(
            gau,
            compat=float(params.w2),
            kernel=dcrf.DIAG_KERNEL,
            normalization=dcrf.NORMALIZE_SYMMETRIC,
        )
    q = np.asarray(crf.inference(int(params.iterations)), dtype=np.float32)
    return q.reshape(c, h, w)


def labels_from_marginals(
    q: np.ndarray, valid: np.ndarray | None = None, dst_scheme: str = CRF_SCHEME
) -> np.ndarray:
    """Argmax of ``Q`` as uint8 class ids of ``dst_scheme``; 255 where ``valid`` is False."""
    ids = np.asarray(scheme(dst_scheme).ids, dtype=np.uint8)
    out = ids[np.argmax(q, axis=0)]
    if valid is not None:
        out = np.where(valid, out, np.uint8(IGNORE)).astype(np.uint8)
    return out


def refine_landcover(
    landcover: np.ndarray,
    image: np.ndarray | None,
    params: CRFParams,
    *,
    src_scheme: str = "dynamic-world",
    confidence: float = 0.8,
    height: np.ndarray | None = None,
    origin: tuple[int, int] = (0, 0),
    nodata: int | None = IGNORE,
) -> np.ndarray:
    """Refine a land cover raster (already on the imagery grid) in one pass.

    Args:
        landcover: ``(bands, H, W)`` land cover of ``src_scheme`` (labels, or labels +
            probabilities), resampled onto the imagery grid.
        image: ``(bands, H, W)`` imagery in the preset's units.
        params: CRF parameters (a preset).
        src_scheme: the land cover's class scheme.
        confidence: confidence given to labels of a label-only product.
        height: optional height above ground (DSM - DEM).
        origin: global pixel offset of this window.
        nodata: land cover value meaning no data.

    Returns:
        uint8 ``(H, W)`` ids of the ``crf7`` scheme; 255 where the land cover has no data.
    """
    probs, valid = landcover_probabilities(
        landcover, src_scheme, confidence=confidence, nodata=nodata
    )
    q = dense_crf(probs, image, params, height=height, origin=origin)
    return labels_from_marginals(q, valid)
