# Frame refiner (`--refiner crf`): a dense CRF in the image domain conditioned on the preprocessed
# 8-bit thermal frame (one band, 0-255), with the unary's settings (`refiner:`). Tuned with
# `bench/frame_crf.py tune --campaign <small, seed 1> --trials 50 --start thermal-frame-handset
# --seed 2`: Optuna TPE, boundary loss averaged over CM-6 and CM-3, the 12 frames of a generated
# `small` campaign (seed 1, generator at commit 7ea580a); evaluated in docs/crf.md on seed 0.
# boundary_width ended near its range's top (30 px). The hand-set values: `thermal-frame-handset`.
# Speed (issue 18): mean field on a grid 2x coarser with the marginals upsampled bilinearly and 8
# iterations instead of 5 at full resolution: 0.40x the time, mIoU within 0.0001 or better on the
# generated `tune` and `other` campaigns (docs/crf.md). The CRF as tuned: downsample 1, iterations 5
# (`--option downsample=1 --option iterations=5`).
name: thermal-frame
description: frame refiner, preprocessed thermal (uint8) as the only band; tuned (boundary loss)
source: bench/frame_crf.py tune, 50 Optuna TPE trials on generated small campaign seed 1
objective: boundary
bands: [thermal]
band_units: 8-bit preprocessed thermal (0-255)
refiner:
  min_confidence: 0.3771
  max_confidence: 0.7233
  boundary_width: 29.62
w1: 3.276
w2: 0.125
theta_alpha: 17.75
theta_gamma: 4.614
theta_beta: [2.887]
theta_height: null
iterations: 8
downsample: 2
upsample: bilinear
