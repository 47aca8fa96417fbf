# Frame refiner (`--refiner crf`): a dense CRF in the image domain conditioned on the preprocessed
# 8-bit thermal frame (one band, 0-255), with the unary's settings (`refiner:`). Tuned with
# `bench/frame_crf.py tune --campaign <small, seed 1> --trials 50 --start thermal-frame-handset`:
# Optuna TPE, boundary loss averaged over CM-6 and CM-3, 12 frames of a generated `small` campaign
# (seed 1; evaluation in docs/crf.md on seed 0). The hand-set values are `thermal-frame-handset`.
name: thermal-frame
description: frame refiner, preprocessed thermal (uint8) as the only band; tuned (boundary loss)
source: bench/frame_crf.py tune, 50 Optuna TPE trials on generated small campaign seed 1
objective: boundary
bands: [thermal]
band_units: 8-bit preprocessed thermal (0-255)
refiner:
  min_confidence: 0.2185
  max_confidence: 0.391
  boundary_width: 10.7329
w1: 3.314
w2: 0.01974
theta_alpha: 15.28
theta_gamma: 2.758
theta_beta: [5.035]
theta_height: null
iterations: 5
