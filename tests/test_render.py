"""Projection against an independent analytic ray-surface computation.

The reference never touches autoseg.geo: pixels are undistorted with OpenCV's iterative inverse,
rays rotated with scipy's Rotation (yaw/pitch/roll and the mount), the grid convergence and scale
factor come from PROJ's ``get_factors`` and the map position from a pyproj Transformer; each ray
is intersected in closed form with the terrain ``H = c + a dE + b dN`` including the
Earth-curvature drop ``d^2 / 2R`` (a quadratic in the ray parameter), and the class is an
analytic 10 m checkerboard.
"""

import cv2
import numpy as np
import pytest
from affine import Affine
from pyproj import Proj, Transformer
from scipy import ndimage
from scipy.spatial.transform import Rotation

from autoseg.geo.camera import CameraModel, CameraMount
from autoseg.geo.pose import camera_pose
from autoseg.geo.rotations import quat_from_euler_zyx
from autoseg.geo.utm import MapFrame
from autoseg.render import SKY, UNKNOWN, LabelRenderer
from autoseg.terrain import MeshSpec, SemanticTerrain, build_mesh

R_EARTH = 6_371_000.0
CRS = "EPSG:32611"  # central meridian -117
DIST = (-0.25, 0.07, 0.0008, -0.0006, -0.008)
PINHOLE = CameraModel(320, 256, 300.0, 302.0, 161.3, 126.8)
DISTORTED = CameraModel(320, 256, 300.0, 302.0, 161.3, 126.8, DIST)
SPEC = MeshSpec(forward_m=3000.0, lateral_m=3000.0, backward_m=1500.0)
CLASSES = np.array([2, 7], dtype=np.uint8)


@pytest.fixture(scope="module")
def renderers():
    with LabelRenderer(PINHOLE) as a, LabelRenderer(DISTORTED) as b:
        yield {False: a, True: b}


def checker(e, n):
    return CLASSES[((np.floor(e / 10.0) + np.floor(n / 10.0)) % 2).astype(int)]


def make_terrain(e0, n0, a, b, c, half=4500.0):
    """10 m checkerboard land cover and a 30 m planar DEM around (e0, n0) (grid-aligned)."""
    x0 = np.floor((e0 - half) / 30.0) * 30.0
    y1 = np.floor((n0 + half) / 30.0) * 30.0
    size = int(2 * half / 30.0)
    lt = Affine(10.0, 0, x0, 0, -10.0, y1)
    cc, rr = np.meshgrid(np.arange(3 * size), np.arange(3 * size))
    lc = checker(x0 + (cc + 0.5) * 10.0, y1 - (rr + 0.5) * 10.0)
    et = Affine(30.0, 0, x0, 0, -30.0, y1)
    cc, rr = np.meshgrid(np.arange(size), np.arange(size))
    el = c + a * (x0 + (cc + 0.5) * 30.0 - e0) + b * (y1 - (rr + 0.5) * 30.0 - n0)
    return SemanticTerrain(lc, lt, el.astype(np.float32), et, CRS)


def reference(camera, lat, lon, h_cam, ypr_deg, mount_ypr_deg, a, b, c, classify=checker):
    """Analytic labels (and whether a pixel is comparable) for every raw pixel."""
    v, u = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)
    pix = np.stack([u.ravel(), v.ravel()], 1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    xy = cv2.undistortPointsIter(pix, camera.K, camera.dist_coeffs, None, None, crit).reshape(-1, 2)
    ray_cam = np.column_stack([xy, np.ones(len(xy))])
    cam_axes_in_body = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float)  # forward camera
    r_body_cam = (
        Rotation.from_euler("ZYX", mount_ypr_deg, degrees=True).as_matrix() @ cam_axes_in_body
    )
    r_ned_body = Rotation.from_euler("ZYX", ypr_deg, degrees=True).as_matrix()
    ray_ned = ray_cam @ (r_ned_body @ r_body_cam).T
    ray_ned /= np.linalg.norm(ray_ned, axis=1, keepdims=True)
    f = Proj(CRS).get_factors(lon, lat)
    gamma = -np.radians(f.meridian_convergence)  # PROJ: true north -> grid north; ours: the reverse
    k = f.meridional_scale
    north, east, up = ray_ned[:, 0], ray_ned[:, 1], -ray_ned[:, 2]
    gx = east * np.cos(gamma) + north * np.sin(gamma)
    gy = -east * np.sin(gamma) + north * np.cos(gamma)
    e0, n0 = Transformer.from_crs("EPSG:4326", CRS, always_xy=True).transform(lon, lat)
    # ray: ground metres t * (gx, gy, up); terrain: c + a k t gx + b k t gy - t^2 (gx^2+gy^2) / 2R
    qa = (gx**2 + gy**2) / (2 * R_EARTH)
    qb = up - a * k * gx - b * k * gy
    qc = h_cam - c
    disc = qb**2 - 4 * qa * qc
    hit = (disc >= 0) & (qb < 0)
    t = np.where(hit, 2 * qc / (-qb + np.sqrt(np.maximum(disc, 0))), np.inf)
    d = t * np.hypot(gx, gy)
    e = e0 + k * t * gx
    n = n0 + k * t * gy
    labels = np.full(len(t), 253, dtype=np.uint8)  # 253: not compared
    near = hit & (d < 0.9 * 1500.0)
    labels[near] = classify(e[near], n[near])
    labels[np.degrees(np.arcsin(up)) > 0.3] = SKY
    # below the geometric horizon of the lowest terrain (flat cases) and far outside the window
    dip = np.arccos(R_EARTH / (R_EARTH + h_cam - c))
    beyond = (
        hit & (d > 2.0 * np.hypot(3000.0, 1500.0)) & (np.arcsin(up) < -dip - 1e-3) & (a == b == 0)
    )
    shape = (camera.height, camera.width)
    return labels.reshape(shape), beyond.reshape(shape), (e0, n0)


def away_from_boundaries(ref, radius=2):
    size = 2 * radius + 1
    same = ndimage.maximum_filter(ref, size) == ndimage.minimum_filter(ref, size)
    return same & (ref != 253)


CASES = {
    # name: (lat, lon, height, vehicle yaw/pitch/roll deg, mount yaw/pitch/roll deg,
    #        plane a, b, c, distortion)
    "flat_oblique_pinhole": (40.0, -117.0, 120.0, (30, -30, 0), (0, 0, 0), 0.0, 0.0, 20.0, False),
    "flat_oblique_distorted": (40.0, -117.0, 120.0, (30, -30, 0), (0, 0, 0), 0.0, 0.0, 20.0, True),
    "sloped_mount_roll_far_zone": (
        40.0,
        -114.1,
        150.0,
        (200, -5, 12),
        (8, -30, 6),
        0.06,
        -0.04,
        35.0,
        True,
    ),
    "sloped_steep_45_far_zone": (
        40.0,
        -114.1,
        90.0,
        (-60, 2, -7),
        (0, -45, 0),
        -0.03,
        0.05,
        10.0,
        False,
    ),
    "horizon_sky_rows": (40.0, -114.1, 80.0, (110, -3, 4), (0, -12, 0), 0.0, 0.0, 0.0, True),
    "horizon_sloped_pinhole": (
        40.0,
        -117.0,
        60.0,
        (-20, 0, -3),
        (0, -15, 0),
        0.0,
        0.02,
        5.0,
        False,
    ),
}


def pose_under_test(lat, lon, h, ypr_deg, mount_ypr_deg):
    """The autoseg camera pose for a vehicle yaw/pitch/roll and a mount given as camera yaw/pitch/roll.

    The mount quaternion is built with scipy (camera axes: z forward = body x) so that only the
    composition inside ``camera_pose`` is under test.
    """
    r_mount = Rotation.from_euler("ZYX", mount_ypr_deg, degrees=True).as_matrix() @ np.array(
        [[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float
    )
    qx, qy, qz, qw = Rotation.from_matrix(r_mount).as_quat()
    q = quat_from_euler_zyx(*np.radians(ypr_deg))
    return camera_pose(lat, lon, h, q, CameraMount((qw, qx, qy, qz)), MapFrame(CRS))


@pytest.mark.parametrize("name", list(CASES))
def test_projection_matches_analytic_reference(renderers, name):
    lat, lon, h, ypr, mypr, a, b, c, distorted = CASES[name]
    camera = DISTORTED if distorted else PINHOLE
    ref, beyond, (e0, n0) = reference(camera, lat, lon, h, ypr, mypr, a, b, c)
    terrain = make_terrain(e0, n0, a, b, c)
    pose = pose_under_test(lat, lon, h, ypr, mypr)
    mesh = build_mesh(terrain, pose, camera, SPEC)
    out = renderers[distorted].render(mesh, pose)
    assert out.labels.shape == (camera.height, camera.width)
    mask = away_from_boundaries(ref)
    assert mask.mean() > 0.2, "test scene has too few comparable pixels"
    agreement = (out.labels[mask] == ref[mask]).mean()
    assert agreement >= 0.99, f"{name}: agreement {agreement:.4f}"
    # rays below the horizon that meet the ground far beyond the window are unknown, never sky
    if beyond.any():
        assert np.all(out.labels[beyond] == UNKNOWN)
    if name.startswith("horizon"):
        assert (ref == SKY).mean() > 0.1 and np.all(out.labels[ref == SKY] == SKY)
        assert beyond.sum() > 100 or name != "horizon_sky_rows"
    # depth is 0 exactly where nothing was met
    assert not np.any((out.depth > 0) & (out.labels == SKY))
    assert np.all(out.depth[np.isin(out.labels, CLASSES)] > 0)


def test_half_pixel_convention_depth_matches_analytic(renderers):
    """Rendered pinhole depth equals the analytic z of the ray through each pixel centre.

    A half-pixel error in the OpenGL projection shifts the depth field by 0.5 px, which on this
    oblique plane is a relative depth error of ~1e-3; the bound is 1e-4.
    """
    lat, lon, h = 40.0, -117.0, 100.0
    frame = MapFrame(CRS)
    pose = camera_pose(
        lat,
        lon,
        h,
        quat_from_euler_zyx(0.4, np.radians(-35), np.radians(5)),
        CameraMount((0.5, 0.5, 0.5, 0.5)),
        frame,
    )
    e0, n0 = frame.to_map(lat, lon)
    terrain = make_terrain(float(e0), float(n0), 0.0, 0.0, 0.0)
    mesh = build_mesh(terrain, pose, PINHOLE, SPEC, curvature=False)
    depth = renderers[False].render_pinhole_depth(mesh, pose)
    v, u = np.mgrid[0 : PINHOLE.height, 0 : PINHOLE.width]
    rays = np.stack(
        [(u - PINHOLE.cx) / PINHOLE.fx, (v - PINHOLE.cy) / PINHOLE.fy, np.ones(u.shape)], -1
    )
    down = rays @ pose.R_render_cam[2]  # z component in the render frame of the z=1 ray
    with np.errstate(divide="ignore"):
        z = np.where(down < 0, -pose.height / down, 0.0)
    ok = (z > 0) & (z < 1000) & (depth > 0)
    assert ok.mean() > 0.5
    rel = np.abs(depth[ok] - z[ok]) / z[ok]
    assert np.median(rel) < 1e-4, np.median(rel)
    assert np.percentile(rel, 99) < 1e-3


@pytest.mark.parametrize(
    "ypr,mount", [((0, 0, 0), (0, -90, 0)), ((45, 0, 20), (0, -45, 0)), ((10, 0, -35), (0, -60, 0))]
)
def test_mesh_covers_everything_visible(renderers, ypr, mount):
    """Straight down, 45 deg down with roll, steep with strong roll: every pixel whose ray meets
    the ground inside the window gets a land class."""
    lat, lon, h = 40.0, -114.1, 300.0
    ref, _, (e0, n0) = reference(DISTORTED, lat, lon, h, ypr, mount, 0.0, 0.0, 0.0)
    terrain = make_terrain(e0, n0, 0.0, 0.0, 0.0)
    pose = pose_under_test(lat, lon, h, ypr, mount)
    out = renderers[True].render(build_mesh(terrain, pose, DISTORTED, SPEC), pose)
    ground = np.isin(ref, CLASSES)
    assert ground.mean() > 0.3
    assert np.all(np.isin(out.labels[ground], CLASSES))


def test_unknown_ground_is_never_sky(renderers):
    lat, lon, h = 40.0, -117.0, 120.0
    frame = MapFrame(CRS)
    pose = camera_pose(
        lat,
        lon,
        h,
        quat_from_euler_zyx(0.0, np.radians(-25), 0.0),
        CameraMount((0.5, 0.5, 0.5, 0.5)),
        frame,
    )
    e0, n0 = frame.to_map(lat, lon)
    terrain = make_terrain(float(e0), float(n0), 0.0, 0.0, 0.0)
    lc = terrain.landcover.copy()
    el = terrain.elevation.copy()
    lt, et = terrain.landcover_transform, terrain.elevation_transform
    col_cam = int((e0 - lt.c) / 10.0)
    lc[:, col_cam + 1 :] = 255  # land cover nodata east of the camera
    el[:, : int((e0 - et.c) / 30.0)] = np.nan  # elevation nodata west of the camera
    t2 = SemanticTerrain(lc, lt, el, et, CRS)
    out = renderers[False].render(build_mesh(t2, pose, PINHOLE, SPEC), pose)
    below = out.depth > 0
    assert (out.labels == UNKNOWN).mean() > 0.3
    assert np.isin(out.labels[below], list(CLASSES) + [UNKNOWN]).all()
    # every pixel below the horizontal is ground (known or not), never sky
    rays = PINHOLE.pixel_rays() @ pose.R_render_cam.T
    assert not np.any(out.labels[rays[..., 2] < -0.01] == SKY)
    # the camera looks north: the left half of the image is west (NaN DEM) -> unknown
    assert np.all(out.labels[150:, :60] == UNKNOWN)
    assert np.all(out.labels[150:, -40:] == UNKNOWN)
    assert np.isin(out.labels[150:, 140:180], CLASSES).mean() > 0.5


def test_renderer_rejects_mesh_of_another_pose(renderers):
    frame = MapFrame(CRS)
    p1 = camera_pose(
        40.0,
        -117.0,
        100.0,
        quat_from_euler_zyx(0, -0.5, 0),
        CameraMount((0.5, 0.5, 0.5, 0.5)),
        frame,
    )
    p2 = camera_pose(
        40.001,
        -117.0,
        100.0,
        quat_from_euler_zyx(0, -0.5, 0),
        CameraMount((0.5, 0.5, 0.5, 0.5)),
        frame,
    )
    e0, n0 = frame.to_map(40.0, -117.0)
    mesh = build_mesh(make_terrain(float(e0), float(n0), 0, 0, 0), p1, PINHOLE, SPEC)
    with pytest.raises(ValueError, match="another pose"):
        renderers[False].render(mesh, p2)


_PLATFORM_SCRIPT = """
import os, sys
sys.path.insert(0, {tests!r})
import numpy as np
from test_render import CASES, DISTORTED, SPEC, make_terrain, pose_under_test, reference
from autoseg.render import LabelRenderer
from autoseg.terrain import build_mesh
lat, lon, h, ypr, mypr, a, b, c, _ = CASES["sloped_mount_roll_far_zone"]
ref, _, (e0, n0) = reference(DISTORTED, lat, lon, h, ypr, mypr, a, b, c)
pose = pose_under_test(lat, lon, h, ypr, mypr)
with LabelRenderer(DISTORTED) as r:
    out = r.render(build_mesh(make_terrain(e0, n0, a, b, c), pose, DISTORTED, SPEC), pose)
np.save({out!r}, out.labels)
"""


@pytest.mark.slow
def test_osmesa_and_egl_give_the_same_labels(tmp_path):
    """OSMesa (no framebuffer objects: another readback path) and EGL render identical labels."""
    import os
    import subprocess
    import sys

    platform = "osmesa"
    tests = os.path.dirname(os.path.abspath(__file__))
    paths = {}
    for plat in ("egl", platform):
        out = tmp_path / f"{plat}.npy"
        env = dict(os.environ, PYOPENGL_PLATFORM=plat)
        subprocess.run(
            [sys.executable, "-c", _PLATFORM_SCRIPT.format(tests=tests, out=str(out))],
            env=env,
            check=True,
            timeout=300,
        )
        paths[plat] = np.load(out)
    same = (paths["egl"] == paths[platform]).mean()
    assert same > 0.999, same
    assert np.isin(paths[platform], CLASSES).mean() > 0.5


DETAIL_CLASSES = np.array([3, 5], dtype=np.uint8)


def test_detail_layer_is_looked_up_per_pixel(renderers):
    """A 1 m detail layer over part of the view: its classes inside, the base's outside.

    Detail: 20 m squares of ids 3/5 offset 5 m from the base's 10 m checkerboard of 2/7, over a
    box covering part of the view, with a nodata hole (the base shows through it).
    """
    lat, lon, h, ypr, mypr, a, b, c, distorted = CASES["flat_oblique_distorted"]
    e0, n0 = Transformer.from_crs("EPSG:4326", CRS, always_xy=True).transform(lon, lat)
    box = (np.floor(e0) - 300.0, np.floor(n0) + 150.0, np.floor(e0) + 500.0, np.floor(n0) + 700.0)
    hole = (box[0] + 300.0, box[1] + 100.0, box[0] + 400.0, box[1] + 200.0)

    def in_box(e, n, bx):
        return (e >= bx[0]) & (e < bx[2]) & (n >= bx[1]) & (n < bx[3])

    def fine(e, n):
        parity = (np.floor((e - 5) / 20.0) + np.floor((n - 5) / 20.0)) % 2
        return DETAIL_CLASSES[parity.astype(int)]

    def truth(e, n):
        use = in_box(e, n, box) & ~in_box(e, n, hole)
        return np.where(use, fine(e, n), checker(e, n))

    ref, _, _ = reference(DISTORTED, lat, lon, h, ypr, mypr, a, b, c, classify=truth)
    base = make_terrain(e0, n0, a, b, c)
    cols, rows = int(box[2] - box[0]), int(box[3] - box[1])
    cc, rr = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    ee, nn = box[0] + cc, box[3] - rr
    detail = np.where(in_box(ee, nn, hole), 255, fine(ee, nn)).astype(np.uint8)
    terrain = SemanticTerrain(
        base.landcover,
        base.landcover_transform,
        base.elevation,
        base.elevation_transform,
        CRS,
        detail,
        Affine(1.0, 0, box[0], 0, -1.0, box[3]),
    )
    pose = camera_pose(
        lat,
        lon,
        h,
        quat_from_euler_zyx(*np.radians(ypr)),
        CameraMount((0.5, 0.5, 0.5, 0.5)),
        MapFrame(CRS),
    )
    out = renderers[distorted].render(build_mesh(terrain, pose, DISTORTED, SPEC), pose)
    plain = renderers[distorted].render(build_mesh(base, pose, DISTORTED, SPEC), pose)
    mask = away_from_boundaries(ref)
    in_detail = mask & np.isin(ref, DETAIL_CLASSES)
    in_base = mask & np.isin(ref, CLASSES)
    assert in_detail.mean() > 0.05 and in_base.mean() > 0.02, "scene must show both layers"
    assert (out.labels[in_detail] == ref[in_detail]).mean() >= 0.99
    assert (out.labels[in_base] == ref[in_base]).mean() >= 0.99
    # the detail layer never makes a pixel unknown that the base knows, and changes nothing else
    assert not np.any((out.labels == UNKNOWN) & (plain.labels != UNKNOWN))
    same = ~np.isin(out.labels, DETAIL_CLASSES)
    np.testing.assert_array_equal(out.labels[same], plain.labels[same])
