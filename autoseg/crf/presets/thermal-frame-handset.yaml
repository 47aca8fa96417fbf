# The hand-set starting values of the frame refiner, kept for comparison (the shipped
# `thermal-frame` preset is tuned). Frame refiner (`--refiner crf`): a dense CRF in the image domain conditioned on the preprocessed
# 8-bit thermal frame (one band, 0-255). Not tuned by the paper: hand-set starting values (a
# bilateral kernel that reaches a few tens of pixels and cuts at thermal contrasts of ~10 grey
# levels, plus a small smoothness kernel); tune them with flows/crf_tuning.py on a campaign.
name: thermal-frame-handset
description: hand-set frame refiner values (before tuning), preprocessed thermal (uint8) as the only band
refiner: {min_confidence: 0.4, max_confidence: 0.9, boundary_width: 8.0}
source: hand-set
objective: null
bands: [thermal]
band_units: 8-bit preprocessed thermal (0-255)
w1: 10.0
w2: 3.0
theta_alpha: 40.0
theta_gamma: 3.0
theta_beta: [10.0]
theta_height: null
iterations: 5
