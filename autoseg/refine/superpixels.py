"""Superpixel mask generators from scikit-image: SLIC and Felzenszwalb-Huttenlocher.

Both run as the paper ran them (Sec. VI-B): on the 8-bit preprocessed thermal frame
(:func:`autoseg.thermal.preprocess`) replicated to three channels. For three-channel input
scikit-image's SLIC converts to CIELAB (``convert2lab=True``): a grey pixel of value ``g`` gets
``L = 0..100`` and ``a = b = 0``, so the colour distance is in L units and ``compactness=10``
weighs space against intensity exactly as in the paper's runs. Felzenszwalb's graph weights are
Euclidean distances over the three (equal) channels of the float image in [0, 1], i.e.
``sqrt(3)`` times the grey difference, again as the paper's three-channel input had it.

Both produce a partition (:class:`autoseg.refine.base.Segments` with a ``label_map``), every pixel
in exactly one segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autoseg.refine.base import Segments


def _as_rgb(image: np.ndarray) -> np.ndarray:
    """Check a preprocessed frame and replicate it to three channels."""
    image = np.asarray(image)
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(
            f"mask generators take the preprocessed frame as uint8 (H, W), got {image.dtype} "
            f"{image.shape}; run autoseg.thermal.preprocess on the raw frame first"
        )
    return np.repeat(image[:, :, None], 3, axis=2)


@dataclass
class SlicGenerator:
    """SLIC superpixels (Achanta et al. 2012) via :func:`skimage.segmentation.slic`.

    Attributes:
        n_segments: the approximate number of segments asked for (paper: 100).
        compactness: balance of intensity (Lab L) and space distance (paper: 10).
        sigma: width of the Gaussian pre-smoothing, in pixels (paper: 0.4).
        enforce_connectivity: merge disconnected fragments (scikit-image's default, True).
    """

    n_segments: int = 100
    compactness: float = 10.0
    sigma: float = 0.4
    enforce_connectivity: bool = True
    name: str = "slic"

    def __post_init__(self) -> None:
        if self.n_segments < 1:
            raise ValueError(f"slic: n_segments must be >= 1, got {self.n_segments}")
        if self.compactness <= 0:
            raise ValueError(f"slic: compactness must be > 0, got {self.compactness}")
        if self.sigma < 0:
            raise ValueError(f"slic: sigma must be >= 0, got {self.sigma}")

    def generate(self, image: np.ndarray) -> Segments:
        """Return the SLIC partition of the uint8 ``(H, W)`` preprocessed frame."""
        from skimage.segmentation import slic

        rgb = _as_rgb(image)
        labels = slic(
            rgb,
            n_segments=self.n_segments,
            compactness=self.compactness,
            sigma=self.sigma,
            enforce_connectivity=self.enforce_connectivity,
            start_label=0,
            channel_axis=-1,
            convert2lab=True,
        )
        return Segments(label_map=labels.astype(np.int32, copy=False))


@dataclass
class FelzenszwalbGenerator:
    """Felzenszwalb-Huttenlocher graph segmentation via :func:`skimage.segmentation.felzenszwalb`.

    Attributes:
        scale: the merging threshold scale; larger means larger segments (paper: 1e4).
        sigma: width of the Gaussian pre-smoothing, in pixels (paper: 0, none).
        min_size: segments smaller than this are merged into a neighbour (scikit-image's 50).
    """

    scale: float = 1e4
    sigma: float = 0.0
    min_size: int = 50
    name: str = "felzenszwalb"

    def __post_init__(self) -> None:
        if self.scale <= 0:
            raise ValueError(f"felzenszwalb: scale must be > 0, got {self.scale}")
        if self.sigma < 0:
            raise ValueError(f"felzenszwalb: sigma must be >= 0, got {self.sigma}")
        if self.min_size < 0:
            raise ValueError(f"felzenszwalb: min_size must be >= 0, got {self.min_size}")

    def generate(self, image: np.ndarray) -> Segments:
        """Return the Felzenszwalb partition of the uint8 ``(H, W)`` preprocessed frame."""
        from skimage.segmentation import felzenszwalb

        rgb = _as_rgb(image)
        labels = felzenszwalb(
            rgb, scale=self.scale, sigma=self.sigma, min_size=self.min_size, channel_axis=-1
        )
        return Segments(label_map=labels.astype(np.int32, copy=False))
