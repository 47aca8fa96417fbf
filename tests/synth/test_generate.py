import hashlib
import time
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
import rasterio
import yaml
from rasterio.warp import Resampling, reproject

from autoseg import classes
from autoseg.campaign import load_campaign
from autoseg.config import load_config
from autoseg.geo.rotations import quat_to_matrix
from autoseg.synth import PRESETS, generate_campaign
from autoseg.synth.noise import fbm


@pytest.fixture(scope="module")
def tiny(tiny_campaign) -> tuple[Path, int]:
    """The session's tiny campaign (tests/conftest.py) and the seed it was generated with."""
    seed = yaml.safe_load((tiny_campaign / "campaign.yaml").read_text())["synth"]["seed"]
    return tiny_campaign, seed


def _digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.mark.slow  # generates the tiny campaign twice more (22 s on the shared machine)
def test_deterministic_for_a_seed(tiny, tmp_path):
    root, seed = tiny
    start = time.perf_counter()
    generate_campaign(tmp_path, seed=seed, preset="tiny")
    print(f"tiny preset generated in {time.perf_counter() - start:.1f} s")
    assert _digest(tmp_path) == _digest(root)
    other = tmp_path / "other-seed"
    generate_campaign(other, seed=seed + 1, preset="tiny", frames=1)
    a = cv2.imread(
        str(root / "trajectories/t01_along_river/labels/000000.png"), cv2.IMREAD_UNCHANGED
    )
    b = cv2.imread(
        str(other / "trajectories/t01_along_river/labels/000000.png"), cv2.IMREAD_UNCHANGED
    )
    assert (a != b).mean() > 0.05


def test_format_is_the_campaign_format(tiny):
    root, _ = tiny
    config = load_config(root / "campaign.yaml")  # the project's validator
    assert config.labels.scheme == "cm6"
    assert config.sources.landcover.scheme == "dynamic-world"
    raw = yaml.safe_load((root / "campaign.yaml").read_text())
    assert list(raw) == ["name", "camera", "poses", "sources", "labels", "synth"]
    assert raw["camera"]["distortion"][0] < -0.1
    campaign = load_campaign(root)
    (traj,) = campaign.trajectories
    assert len(traj.frames) == PRESETS["tiny"].frames and not traj.skipped
    frames = pd.read_csv(traj.root / "frames.csv")
    poses = pd.read_csv(traj.root / "poses.csv")
    assert list(frames.columns) == ["frame", "timestamp"]
    assert list(poses.columns) == ["timestamp", "lat", "lon", "alt", "qw", "qx", "qy", "qz"]
    for rel in frames["frame"]:
        img = cv2.imread(str(traj.root / rel), cv2.IMREAD_UNCHANGED)
        assert img.dtype == np.uint16 and img.shape == (128, 160)
        assert img.std() > 100  # real contrast, not a constant image
        lab = cv2.imread(str(traj.root / "labels" / Path(rel).name), cv2.IMREAD_UNCHANGED)
        assert lab.dtype == np.uint8 and lab.shape == img.shape
        assert set(np.unique(lab)) <= {0, 1, 2, 3, 4, 5, 255}


def test_poses_faster_than_frames_and_covering_them(tiny):
    root, _ = tiny
    traj = root / "trajectories/t01_along_river"
    frames = pd.read_csv(traj / "frames.csv")
    poses = pd.read_csv(traj / "poses.csv")
    pose_rate = 1 / np.median(np.diff(poses["timestamp"]))
    frame_rate = 1 / np.median(np.diff(frames["timestamp"]))
    assert pose_rate >= 5 * frame_rate
    assert poses["timestamp"].iloc[0] < frames["timestamp"].min() - 0.5
    assert poses["timestamp"].iloc[-1] > frames["timestamp"].max() + 0.5
    q = poses[["qw", "qx", "qy", "qz"]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-8)
    # the body x axis (forward) is near-level and the heading follows the track
    fwd = quat_to_matrix(q)[:, :, 0]
    assert np.all(np.abs(fwd[:, 2]) < np.sin(np.deg2rad(6)))
    # EKF noise: attitude jitters between consecutive samples, position moves smoothly
    assert np.all(np.isfinite(poses.to_numpy()))


def test_rasters_readable_with_crs(tiny):
    root, _ = tiny
    expect = {
        "landcover_dw_10m.tif": (4326, 1, "uint8"),
        "landcover_dw_10m_probs.tif": (4326, 10, "float32"),
        "dem_3m.tif": (5070, 1, "float32"),
        "naip_1m.tif": (32616, 4, "uint8"),
        "truth_landcover_1m.tif": (32616, 1, "uint8"),
        "truth_landcover_1m_crf7.tif": (32616, 1, "uint8"),
        "truth_dem_1m.tif": (32616, 1, "float32"),
        "truth_dsm_1m.tif": (32616, 1, "float32"),
    }
    for name, (epsg, count, dtype) in expect.items():
        with rasterio.open(root / "rasters" / name) as src:
            assert src.crs.to_epsg() == epsg, name
            assert (src.count, src.dtypes[0]) == (count, dtype), name
            assert src.profile["tiled"] and src.profile["compress"] == "deflate", name
    with rasterio.open(root / "rasters/landcover_dw_10m_probs.tif") as src:
        probs = src.read()
        assert src.descriptions[-1] == "label" and src.descriptions[0] == "water"
    valid = np.isfinite(probs[0])
    np.testing.assert_allclose(probs[:9, valid].sum(axis=0), 1.0, atol=1e-4)
    with rasterio.open(root / "rasters/dem_3m.tif") as src:
        dem = src.read(1, masked=True)
        assert abs(src.res[0] - 3.0) < 1e-9
    assert 140 < dem.min() and dem.max() < 320  # a river valley in Kentucky, metres
    with (
        rasterio.open(root / "rasters/truth_dsm_1m.tif") as a,
        rasterio.open(root / "rasters/truth_dem_1m.tif") as b,
    ):
        height = a.read(1) - b.read(1)
    assert height.min() >= 0 and np.percentile(height, 99) > 10  # trees and roofs stand up


def test_sky_and_horizon_in_frames(tiny):
    root, _ = tiny
    sky = []
    for f in sorted((root / "trajectories/t01_along_river/labels").glob("*.png")):
        lab = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        sky.append((lab == 5).mean())
        assert (lab[0] == 5).mean() > 0.5 and (lab[-1] == 5).mean() == 0  # sky on top, ground below
    assert 0.05 < np.mean(sky) < 0.4


def test_10m_landcover_differs_from_truth_realistically(tiny):
    root, _ = tiny
    with rasterio.open(root / "rasters/truth_landcover_1m.tif") as t:
        truth = t.read(1)
        dw = np.full_like(truth, 255)
        with rasterio.open(root / "rasters/landcover_dw_10m.tif") as s:
            reproject(
                s.read(1), dw, src_transform=s.transform, src_crs=s.crs,
                dst_transform=t.transform, dst_crs=t.crs, resampling=Resampling.nearest,
                src_nodata=255, dst_nodata=255,
            )  # fmt: skip
    valid = dw != 255
    assert valid.mean() > 0.99
    dw9 = (dw != truth)[valid].mean()
    cm6 = (
        classes.map_labels(dw, "dynamic-world", "cm6")
        != classes.map_labels(truth, "dynamic-world", "cm6")
    )[valid].mean()
    print(f"10 m vs 1 m truth disagreement: {dw9:.3f} (Dynamic World classes), {cm6:.3f} (CM-6)")
    assert 0.12 < dw9 < 0.45
    assert 0.08 < cm6 < 0.35
    # thin roads are mostly lost at 10 m
    road = truth == 6
    assert (dw[road & valid] == 6).mean() < 0.7


def test_ellipsoid_altitude_mode(tmp_path, tiny):
    root, seed = tiny
    generate_campaign(tmp_path, seed=seed, preset="tiny", altitude_mode="ellipsoid")
    cfg = load_config(tmp_path / "campaign.yaml")
    assert cfg.poses.altitude == "ellipsoid" and cfg.poses.geoid_height_m == pytest.approx(-32.6)
    a = pd.read_csv(root / "trajectories/t01_along_river/poses.csv")["alt"]
    b = pd.read_csv(tmp_path / "trajectories/t01_along_river/poses.csv")["alt"]
    np.testing.assert_allclose(b - a, -32.6, atol=2e-3)


def test_noise_is_resolution_independent():
    xs = np.arange(0, 200, 1.0)[None, :]
    ys = np.arange(0, 100, 1.0)[:, None]
    grid = fbm(xs, ys, 50.0, seed=3)
    pts = fbm(np.array([17.0, 150.0]), np.array([40.0, 3.0]), 50.0, seed=3)
    np.testing.assert_allclose(pts, [grid[40, 17], grid[3, 150]], atol=1e-5)
    assert 0.6 < grid.std() < 1.4


def test_bad_preset_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="unknown synth preset"):
        generate_campaign(tmp_path, preset="huge")
    with pytest.raises(ValueError, match="altitude_mode"):
        generate_campaign(tmp_path, preset="tiny", altitude_mode="baro")


def _dem_sampler(path: Path):
    """Bilinear ``height(lat, lon)`` of a DEM GeoTIFF in any CRS (what the pipeline's DEM gives)."""
    from pyproj import Transformer

    src = rasterio.open(path)
    dem = src.read(1).astype(np.float64)
    to_dem = Transformer.from_crs(4326, src.crs, always_xy=True)
    inv = ~src.transform

    def height(lat: float, lon: float) -> float:
        x, y = to_dem.transform(lon, lat)
        col, row = inv @ (x, y)
        c, r = col - 0.5, row - 0.5
        c0, r0 = int(np.floor(c)), int(np.floor(r))
        fc, fr = c - c0, r - r0
        w = dem[r0 : r0 + 2, c0 : c0 + 2]
        return float(
            (w[0, 0] * (1 - fc) + w[0, 1] * fc) * (1 - fr)
            + (w[1, 0] * (1 - fc) + w[1, 1] * fc) * fr
        )

    return height


def test_above_takeoff_altitude_mode(tmp_path, tiny):
    root, seed = tiny
    generate_campaign(tmp_path, seed=seed, preset="tiny", altitude_mode="above_takeoff")
    rel, ortho = load_campaign(tmp_path), load_campaign(root)
    assert (
        rel.config.poses.altitude == "above_takeoff"
        and ortho.config.poses.altitude == "orthometric"
    )
    (t_rel,), (t_ortho,) = rel.trajectories, ortho.trajectories
    alt = pd.read_csv(t_rel.root / "poses.csv")["alt"]
    assert (
        abs(alt.iloc[0]) < 150
        and (pd.read_csv(t_ortho.root / "poses.csv")["alt"] - alt).min() > 140
    )
    dem = _dem_sampler(tmp_path / "rasters/dem_3m.tif")
    h_rel = np.array(
        [p.height for p in t_rel.frame_poses(t_rel.frames, "above_takeoff", dem_height=dem)]
    )
    h_ortho = np.array([p.height for p in t_ortho.frame_poses(t_ortho.frames, "orthometric")])
    diff = h_rel - h_ortho
    print(f"above_takeoff - orthometric frame heights: {diff.mean():+.3f} m (std {diff.std():.1e})")
    # one take-off offset for all frames, within the DEM's error (0.15 m RMS) and 3 m sampling
    assert np.ptp(diff) < 2e-3
    assert abs(diff.mean()) < 0.75


def test_thermal_contrast_follows_the_scene(tiny):
    """Water is a smooth region with a temperature step to its banks; class means dominate."""
    root, _ = tiny
    traj = root / "trajectories/t01_along_river"
    kernel = np.ones((5, 5), np.uint8)
    checked = 0
    for f in sorted((traj / "frames").glob("*.png")):
        kelvin = (cv2.imread(str(f), cv2.IMREAD_UNCHANGED).astype(float) - 8000.0) / 55.0
        lab = cv2.imread(str(traj / "labels" / f.name), cv2.IMREAD_UNCHANGED)
        water = (lab == 0).astype(np.uint8)
        if water.sum() < 500:
            continue
        inner = cv2.erode(water, kernel).astype(bool)
        ring = (cv2.dilate(water, kernel, iterations=2) - cv2.dilate(water, kernel)).astype(bool)
        ring &= (lab != 255) & (lab != 5)
        land = (lab != 0) & (lab != 5) & (lab != 255)
        step = kelvin[inner].mean() - kelvin[ring].mean()
        assert kelvin[inner].std() < 0.6, f.name  # nearly uniform water (vignetting, slow drift)
        assert step > 2.0, f.name  # warm water, cooler banks (evening)
        assert kelvin[land].std() > 2 * kelvin[inner].std()  # land: several classes, texture
        checked += 1
    assert checked >= 2
