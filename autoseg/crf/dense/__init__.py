"""The fully connected CRF of Step 1 (paper, "Land-Use-Land-Cover Refinement").

Energy ``E(x | I) = sum_i psi_u(x_i) + sum_{i<j} psi_p(x_i, x_j)`` with

* the **unary** ``psi_u = -log(clip(p, 0, 1) + eps)`` from the land cover's class probabilities
  (Dynamic World's probability bands merged into the CRF's 7 common classes by taking the
  **maximum** of the bands that merge, then renormalised: :func:`map_probabilities`; or a one-hot
  with a stated confidence for label-only products: :func:`onehot_probabilities`). The maximum,
  not the sum, is what the paper's presets were tuned with: a sum lets a class made of several
  weak source classes (grass + crops + ...) outvote one confident class;
* the **pairwise** potential, the paper's generalised kernel (after Kamnitsas et al.):
  ``mu(x_i, x_j) [ w1 exp(-|p_ij|^2 / (2 theta_alpha^2) - sum_b |I_ij,b|^2 / (2 theta_beta,b^2))
  + w2 exp(-|p_ij|^2 / (2 theta_gamma^2)) ]``: a bilateral kernel over pixel position and every
  imagery band with its own bandwidth, plus a Gaussian position kernel; ``mu`` is Potts. An
  optional height feature (DSM - DEM, metres) joins the bilateral kernel with bandwidth
  ``theta_height``.

Inference is Krähenbühl and Koltun's mean field with permutohedral-lattice filtering
(``pydensecrf``, from the ``pydensecrf2`` wheel). Position features are **global** pixel
coordinates (``origin`` + local index): a tile then splats onto exactly the lattice vertices the
whole raster would, so tiled and untiled runs differ only where the tile's truncated domain
matters (see :mod:`autoseg.crf.tiles`).

Bandwidths are in pixels (position) and in the imagery's own units (bands): the paper's presets
assume 8-bit digital numbers (NAIP's native 0-255 scale); scale other imagery to that range or
tune a preset for it. Presets live as data in ``autoseg/crf/presets/*.yaml``.

Submodules: :mod:`~autoseg.crf.dense.params` (:class:`CRFParams`, presets),
:mod:`~autoseg.crf.dense.unary` (probabilities and the unary),
:mod:`~autoseg.crf.dense.inference` (pairwise features, :func:`dense_crf`) and
:mod:`~autoseg.crf.dense.multiscale` (mean field on a coarser grid, ``CRFParams.downsample``);
the names of the first three are re-exported here.
"""

from __future__ import annotations

from autoseg.crf.dense.inference import (
    dense_crf,
    labels_from_marginals,
    pairwise_features,
    refine_landcover,
)
from autoseg.crf.dense.params import (
    CRF_SCHEME,
    CRFParams,
    CRFValues,
    load_preset,
    params_from_dict,
    preset_names,
    save_preset,
)
from autoseg.crf.dense.unary import (
    DEFAULT_EPS,
    landcover_probabilities,
    map_probabilities,
    onehot_probabilities,
    unary_from_probabilities,
)

__all__ = [
    "CRF_SCHEME",
    "DEFAULT_EPS",
    "CRFParams",
    "CRFValues",
    "dense_crf",
    "labels_from_marginals",
    "landcover_probabilities",
    "load_preset",
    "map_probabilities",
    "onehot_probabilities",
    "pairwise_features",
    "params_from_dict",
    "preset_names",
    "refine_landcover",
    "save_preset",
    "unary_from_probabilities",
]
