# Paper, Tab. "dense-crf-refinement", row RGB: tuned on NAIP RGB minimising the boundary loss.
name: rgb
description: paper's RGB parameters (boundary loss), NAIP red, green, blue
source: paper
objective: boundary
bands: [red, green, blue]
band_units: 8-bit digital numbers (0-255), NAIP's native scale
w1: 47.2
w2: 2.63
theta_alpha: 149.0
theta_gamma: 33.3
theta_beta: [1.14, 1.14, 1.14]
theta_height: null
iterations: 5
