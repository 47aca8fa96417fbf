"""Shared helpers of the importer tests: frames, local rasters around a site."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import rasterio
from affine import Affine

DATA = Path(__file__).resolve().parents[1] / "data"

CAMERA = {
    "width": 64,
    "height": 48,
    "fx": 60.0,
    "fy": 60.0,
    "cx": 31.5,
    "cy": 23.5,
    "mount": {"quaternion_wxyz": [0.5, 0.5, 0.5, 0.5], "translation_m": [0.0, 0.0, 0.0]},
}


def write_frames(folder: Path, n: int, size: tuple[int, int] = (64, 48)) -> list[Path]:
    """``n`` 16-bit one-channel PNG frames ``0000.png ...`` of ``size`` (width, height)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n):
        p = folder / f"{i:04d}.png"
        cv2.imwrite(str(p), np.full((size[1], size[0]), 3000 + i, np.uint16))
        paths.append(p)
    return paths


def write_times(path: Path, times: list[float]) -> Path:
    rows = ["frame,timestamp", *(f"{i:04d}.png,{t:.6f}" for i, t in enumerate(times))]
    path.write_text("\n".join(rows) + "\n")
    return path


def write_site_rasters(folder: Path, lat: float, lon: float, dem_m: float) -> tuple[Path, Path]:
    """A Dynamic World-coded land cover (all trees) and a flat DEM, 0.1 deg around a site."""
    folder.mkdir(parents=True, exist_ok=True)
    n, step = 200, 0.001
    transform = Affine(step, 0.0, lon - n * step / 2, 0.0, -step, lat + n * step / 2)
    profile = {
        "driver": "GTiff",
        "width": n,
        "height": n,
        "count": 1,
        "crs": "EPSG:4326",
        "transform": transform,
    }
    lc, dem = folder / "landcover.tif", folder / "dem.tif"
    with rasterio.open(lc, "w", dtype="uint8", **profile) as dst:
        dst.write(np.ones((1, n, n), np.uint8))
    with rasterio.open(dem, "w", dtype="float32", **profile) as dst:
        dst.write(np.full((1, n, n), dem_m, np.float32))
    return lc, dem


@pytest.fixture
def camera() -> dict:
    return {**CAMERA, "mount": dict(CAMERA["mount"])}


@pytest.fixture
def kit():
    """The helpers above, for test modules (conftest modules are not imported by name)."""
    from types import SimpleNamespace

    return SimpleNamespace(
        DATA=DATA,
        write_frames=write_frames,
        write_times=write_times,
        write_site_rasters=write_site_rasters,
    )
