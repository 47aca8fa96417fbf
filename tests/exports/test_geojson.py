"""GeoJSON footprints: the analytic rectangle of a nadir camera over flat terrain, and a run's export."""

from __future__ import annotations

import json

import numpy as np
import pytest
from affine import Affine
from shapely.geometry import Point, shape

from autoseg.exports.geojson import border_pixels, export_geojson, footprint, polygon_area_m2
from autoseg.geo.camera import CameraModel
from autoseg.geo.pose import CameraPose
from autoseg.geo.utm import MapFrame
from autoseg.terrain import SemanticTerrain

LAT, LON = 38.2262, -84.8912


def flat_terrain(frame: MapFrame, ground_m: float) -> tuple[SemanticTerrain, float, float]:
    e0, n0 = (float(v) for v in frame.to_map(LAT, LON))
    size, res = 200, 5.0
    t = Affine(res, 0, e0 - size * res / 2, 0, -res, n0 + size * res / 2)
    terrain = SemanticTerrain(
        np.zeros((size, size), np.uint8), t, np.full((size, size), ground_m, np.float32), t,
        frame.crs,
    )  # fmt: skip
    return terrain, e0, n0


def nadir_pose(frame: MapFrame, e0: float, n0: float, height: float, tilt_deg: float = 0.0):
    # camera x -> east, image down -> south, optical axis -> down (optionally tilted to the north)
    a = np.deg2rad(tilt_deg)
    r = np.array([[1.0, 0, 0], [0, -np.cos(a), np.sin(a)], [0, -np.sin(a), -np.cos(a)]])
    k = float(frame.scale_factor(LAT, LON))
    return CameraPose(np.array([e0, n0, height]), r, k, 0.0, frame.crs), k


def test_border_pixels_walk_the_outer_pixel_edges():
    cam = CameraModel(4, 2, 2.0, 2.0, 1.5, 0.5)
    uv = border_pixels(cam, per_edge=2)
    assert uv.tolist()[:3] == [[-0.5, -0.5], [1.5, -0.5], [3.5, -0.5]]
    assert uv.tolist()[4:6] == [[3.5, 1.5], [1.5, 1.5]]
    assert len(uv) == 8


def test_nadir_footprint_over_flat_terrain_is_the_analytic_rectangle():
    frame = MapFrame("EPSG:32616")
    ground, alt = 150.0, 120.0
    terrain, e0, n0 = flat_terrain(frame, ground)
    cam = CameraModel(160, 128, 100.0, 100.0, 79.5, 63.5)
    pose, k = nadir_pose(frame, e0, n0, ground + alt)
    e, n, clipped = footprint(cam, pose, terrain, per_edge=8)
    assert clipped == 0
    half_w = alt * np.tan(np.arctan(80 / 100.0))  # altitude x tan(half horizontal FOV) = 96 m
    half_h = alt * np.tan(np.arctan(64 / 100.0))  # 76.8 m
    x, y = (e - e0) / k, (n - n0) / k  # ground metres
    assert np.abs(np.abs(x).max() - half_w) < 1.0
    assert np.abs(np.abs(y).max() - half_h) < 1.0
    corners = np.array([[-half_w, half_h], [half_w, half_h], [half_w, -half_h], [-half_w, -half_h]])
    got = np.stack([x, y], axis=1)[[0, 8, 16, 24]]  # top-left, top-right, bottom-right, bottom-left
    assert np.abs(got - corners).max() < 1.0
    on_edge = np.minimum(np.abs(np.abs(x) - half_w), np.abs(np.abs(y) - half_h))
    assert on_edge.max() < 1.0  # every vertex on the rectangle
    assert polygon_area_m2(x, y) == pytest.approx(4 * half_w * half_h, rel=0.01)
    # control: tilted 10 degrees to the north, the far edge moves to alt x tan(32.6 + 10 deg)
    tilted, _ = nadir_pose(frame, e0, n0, ground + alt, tilt_deg=10.0)
    _, n_t, _ = footprint(cam, tilted, terrain, per_edge=8)
    far = alt * np.tan(np.arctan(64 / 100.0) + np.deg2rad(10.0))  # 110.4 m
    assert ((n_t - n0) / k).max() == pytest.approx(far, abs=1.0)
    assert far - half_h > 30.0


def test_rays_that_miss_the_terrain_end_at_the_range_and_are_counted():
    frame = MapFrame("EPSG:32616")
    terrain, e0, n0 = flat_terrain(frame, 150.0)
    cam = CameraModel(160, 128, 100.0, 100.0, 79.5, 63.5)
    pose, k = nadir_pose(frame, e0, n0, 150.0 + 120.0, tilt_deg=80.0)  # sees the horizon
    e, n, clipped = footprint(cam, pose, terrain, per_edge=8, max_range_m=300.0)
    assert clipped > 0
    assert np.hypot((e - e0) / k, (n - n0) / k).max() == pytest.approx(300.0, abs=1.0)


def test_geojson_export_of_a_run_reads_back_with_shapely(tiny_run, tmp_path):
    out, written = tiny_run
    dest = export_geojson(out, tmp_path / "g", per_edge=4, max_range_m=2000.0)
    feet = json.loads((dest / "footprints.geojson").read_text())["features"]
    paths = json.loads((dest / "flight_paths.geojson").read_text())["features"]
    both = json.loads((dest / "autoseg.geojson").read_text())["features"]
    assert len(feet) == len(written) == 4 and len(paths) == 1 and len(both) == 5
    line = shape(paths[0]["geometry"])
    assert line.geom_type == "LineString" and line.length > 0
    for f in feet:
        poly = shape(f["geometry"])
        assert poly.geom_type == "Polygon" and poly.is_valid
        assert len(f["geometry"]["coordinates"][0]) == 17  # 16 vertices, closed
        ring = np.array(f["geometry"]["coordinates"][0])
        signed = np.sum(ring[:-1, 0] * ring[1:, 1] - ring[1:, 0] * ring[:-1, 1])
        assert signed > 0  # counter-clockwise (RFC 7946)
        p = f["properties"]
        assert f"{p['trajectory']}/{p['stem']}" in written
        assert -85.5 < poly.centroid.x < -84.5 and 37.7 < poly.centroid.y < 38.7
        assert poly.distance(Point(p["camera_lon"], p["camera_lat"])) < 0.01  # within ~1 km
        assert 0 < p["area_m2"] < np.pi * 2000.0**2
