import numpy as np

from autoseg.synth.noise import fbm, fbm_grid, perlin, perlin_grid


def test_perlin_grid_equals_pointwise_perlin():
    x = np.arange(0, 700) / 6.3 - 3.2
    y = np.arange(0, 300) / 4.1 + 11.7
    np.testing.assert_allclose(perlin_grid(x, y, 9), perlin(x[None, :], y[:, None], 9), atol=1e-5)


def test_fbm_grid_matches_fbm_within_interpolation_error():
    x = np.arange(0, 2000, 1.0) + 0.5
    y = 300 - np.arange(0, 600, 1.0)  # north-up rows: decreasing northing
    for wavelength, octaves in [(1400.0, 5), (90.0, 3), (6.0, 3)]:
        a = fbm(x[None, :], y[:, None], wavelength, 4, octaves=octaves, min_wavelength=2.0)
        b = fbm_grid(x, y, wavelength, 4, octaves=octaves, min_wavelength=2.0)
        assert b.shape == (600, 2000)
        assert np.abs(a - b).max() < 0.03, wavelength  # unit-std fields
