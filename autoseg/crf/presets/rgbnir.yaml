# Dense CRF parameters tuned in the paper (Tab. "dense-crf-refinement", row RGB-NIR): Bayesian
# optimisation with Optuna minimising the boundary loss of Bokhovkin et al., NAIP RGB-NIR imagery
# as the conditioning source, Chesapeake Bay Program 1 m labels as the reference.
name: rgbnir
description: paper's RGB-NIR parameters (boundary loss), NAIP red, green, blue, nir
source: paper
objective: boundary
bands: [red, green, blue, nir]
band_units: 8-bit digital numbers (0-255), NAIP's native scale
w1: 47.4
w2: 0.14
theta_alpha: 194.0
theta_gamma: 61.5
theta_beta: [128.0, 0.22, 125.0, 2.71]
theta_height: null
iterations: 5
