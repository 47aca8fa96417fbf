# Paper, Tab. "dense-crf-refinement", row RGB (dagger): tuned minimising weighted cross entropy
# instead of the boundary loss.
name: rgb-wce
description: paper's RGB parameters tuned with weighted cross entropy
source: paper
objective: wce
bands: [red, green, blue]
band_units: 8-bit digital numbers (0-255), NAIP's native scale
w1: 1.0
w2: 1.0
theta_alpha: 195.0
theta_gamma: 200.0
theta_beta: [7.0, 7.0, 7.0]
theta_height: null
iterations: 5
