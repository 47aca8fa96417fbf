"""Synthetic 16-bit thermal frames from a rendered frame of the truth world.

The truth is rendered with the *material* ids as the land cover. The world-tied surface
temperature (:func:`surface_temperature`: the material's mean plus the residual of texture, roof
offsets, shade and moisture, float kelvin, see :meth:`~autoseg.synth.world.World.evaluate`) is
averaged over each pixel's ground footprint around its surface point (from the rendered depth;
``autoseg.synth.campaign``), so the texture stays put on the ground from frame to frame, has no
quantisation steps, and distant grazing pixels are mixtures, not aliased point samples. This
module adds sky (cold, smooth, colder upwards), atmospheric path (towards air temperature with
distance), then the camera: optical blur, vignetting, a per-trajectory column pattern, temporal
noise and a slow gain and offset drift, to counts (about 55 counts per kelvin around 8000).
"""

from __future__ import annotations

import cv2
import numpy as np

from autoseg.synth.world import MEAN_TEMPERATURE_C

SKY, UNKNOWN = 254, 255
AIR_C = 12.0
SKY_HORIZON_C = -20.0  # clear sky: very cold and smooth (about 1.5 K over the 10 degrees seen)
SKY_ZENITH_C = -30.0
COUNTS_PER_K = 55.0
COUNTS_AT_10C = 8000.0


def surface_temperature(material: np.ndarray, residual_k: np.ndarray) -> np.ndarray:
    """World-tied surface temperature (deg C, float32): material mean plus residual."""
    return (MEAN_TEMPERATURE_C[material] + residual_k).astype(np.float32)


class ThermalCamera:
    """The sensor of one trajectory: fixed pattern, drift and noise drawn from ``rng``.

    Args:
        shape: ``(height, width)``.
        rng: random generator (the trajectory's).
    """

    def __init__(self, shape: tuple[int, int], rng: np.random.Generator) -> None:
        self.shape = shape
        self.rng = rng
        h, w = shape
        self.scale = w / 640.0
        self.columns = rng.normal(0.0, 3.0, w).astype(np.float32)[None, :]
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (w / 2)) ** 2
        self.vignette = (-50.0 * r2).astype(np.float32)
        self.drift_phase = rng.uniform(0, 2 * np.pi, 2)

    def frame(
        self, material: np.ndarray, surface_c: np.ndarray, depth_m: np.ndarray, ray_up: np.ndarray,
        t: float,
    ) -> np.ndarray:  # fmt: skip
        """One uint16 frame.

        Args:
            material: rendered material ids ``(H, W)`` (254 sky, 255 unknown).
            surface_c: surface temperature seen by each pixel (deg C; its footprint's mean).
            depth_m: distance along each pixel's ray to the surface, metres (0 = none).
            ray_up: the up component of each pixel's unit ray (sine of its elevation).
            t: seconds since the start of the trajectory (drives the gain drift).
        """
        material = np.asarray(material)
        surface = material < SKY
        temp = np.where(surface, surface_c, 0.0)
        tau = np.exp(-np.maximum(depth_m, 0.0) / 2500.0)
        temp = AIR_C + (temp - AIR_C) * tau
        sky_t = SKY_HORIZON_C + (SKY_ZENITH_C - SKY_HORIZON_C) * np.clip(ray_up, 0.0, 1.0)
        # below the horizon with no surface (unknown): haze at air temperature
        temp = np.where(material == SKY, sky_t, np.where(material == UNKNOWN, AIR_C - 3.0, temp))
        temp = cv2.GaussianBlur(temp.astype(np.float32), (0, 0), 0.9 * max(self.scale, 0.4))
        gain = 1.0 + 0.03 * np.sin(2 * np.pi * t / 120.0 + self.drift_phase[0])
        offset = 35.0 * np.sin(2 * np.pi * t / 90.0 + self.drift_phase[1]) + 0.8 * t
        counts = COUNTS_AT_10C + gain * COUNTS_PER_K * (temp - 10.0) + offset
        counts += self.vignette + self.columns
        counts += self.rng.normal(0.0, 5.0, self.shape).astype(np.float32)
        return np.clip(np.rint(counts), 0, 65535).astype(np.uint16)
