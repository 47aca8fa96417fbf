"""Dense CRF refinement of land cover on high-resolution imagery (paper, Step 1).

* :mod:`autoseg.crf.dense`: the CRF (unary, generalised bilateral + Gaussian kernels, presets).
* :mod:`autoseg.crf.tiles`: large rasters in overlapping, blended tiles on a Dask cluster, written
  as a COG window by window.
* :mod:`autoseg.crf.boundary`: the boundary loss of Bokhovkin et al., weighted cross entropy, mIoU.
* :mod:`autoseg.crf.tune`: the Optuna objective that tunes the CRF against reference land cover.
"""
