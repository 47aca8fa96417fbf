import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from autoseg.geo.camera import FORWARD_LOOKING_MOUNT_WXYZ, CameraMount
from autoseg.geo.pose import EARTH_RADIUS_M, camera_pose, camera_poses, map_to_render, render_to_map
from autoseg.geo.rotations import quat_from_euler_zyx
from autoseg.geo.utm import MapFrame

FRAME = MapFrame("EPSG:32611")
FWD = CameraMount(FORWARD_LOOKING_MOUNT_WXYZ)


def test_camera_30_down_heading_east_on_central_meridian():
    q = quat_from_euler_zyx(np.radians(90), np.radians(-30), 0.0)
    pose = camera_pose(40.0, -117.0, 120.0, q, FWD, FRAME)
    assert pose.convergence_rad == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(pose.optical_axis_render, [np.cos(np.pi / 6), 0, -0.5], atol=1e-9)
    # image right points south (right of an east-looking camera), image down is below the axis
    np.testing.assert_allclose(pose.R_render_cam[:, 0], [0, -1, 0], atol=1e-9)
    np.testing.assert_allclose(pose.R_render_cam[:, 1], [-0.5, 0, -np.cos(np.pi / 6)], atol=1e-9)
    assert pose.height == 120.0


def test_heading_north_with_convergence():
    lat, lon = 40.0, -114.1
    q = quat_from_euler_zyx(0.0, 0.0, 0.0)
    pose = camera_pose(lat, lon, 50.0, q, FWD, FRAME)
    g = FRAME.convergence_rad(lat, lon)
    assert g < 0
    np.testing.assert_allclose(pose.optical_axis_render, [np.sin(g), np.cos(g), 0], atol=1e-9)


def test_mount_composition_matches_scipy():
    ypr = np.radians([37.0, -12.0, 8.0])
    q_ned_body = quat_from_euler_zyx(*ypr)
    # mount: forward camera pitched 25 deg down and rolled 5 deg in the body
    r_body_cam = Rotation.from_euler("ZYX", [0.0, -25.0, 5.0], degrees=True).as_matrix() @ np.array(
        [[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float
    )
    x, y, z, w = Rotation.from_matrix(r_body_cam).as_quat()
    mount = CameraMount((w, x, y, z), (0.3, -0.1, 0.2))
    pose = camera_pose(40.0, -117.0, 80.0, q_ned_body, mount, FRAME)
    r_ned_body = Rotation.from_euler("ZYX", ypr).as_matrix()
    ned_to_enu_up = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]], dtype=float)
    expected = ned_to_enu_up @ r_ned_body @ r_body_cam
    np.testing.assert_allclose(pose.R_render_cam, expected, atol=1e-9)
    e, n = FRAME.to_map(40.0, -117.0)
    off = ned_to_enu_up @ r_ned_body @ np.array([0.3, -0.1, 0.2])
    k = FRAME.scale_factor(40.0, -117.0)
    np.testing.assert_allclose(
        pose.position_map, [e + k * off[0], n + k * off[1], 80 + off[2]], atol=1e-6
    )


def test_vectorised_poses_match_single():
    lat = np.array([40.0, 40.01])
    lon = np.array([-114.1, -114.2])
    h = np.array([60.0, 70.0])
    q = np.stack([quat_from_euler_zyx(0.3, -0.2, 0.1), quat_from_euler_zyx(-1.0, 0.0, 0.2)])
    many = camera_poses(lat, lon, h, q, FWD, FRAME)
    for i in range(2):
        one = camera_pose(lat[i], lon[i], h[i], q[i], FWD, FRAME)
        np.testing.assert_allclose(many[i].R_render_cam, one.R_render_cam)
        np.testing.assert_allclose(many[i].position_map, one.position_map)


def test_bad_quaternion_and_nan():
    with pytest.raises(ValueError, match="unit quaternions"):
        camera_pose(40.0, -117.0, 10.0, np.array([1.0, 0.2, 0, 0]), FWD, FRAME)
    with pytest.raises(ValueError, match="NaN"):
        camera_pose(np.nan, -117.0, 10.0, np.array([1.0, 0, 0, 0]), FWD, FRAME)


def test_map_to_render_scale_and_curvature():
    pose = camera_pose(40.0, -114.1, 100.0, np.array([1.0, 0, 0, 0]), FWD, FRAME)
    k = pose.scale_factor
    e0, n0, h0 = pose.position_map
    p = map_to_render(e0 + 10_000 * k, n0, 100.0, pose)
    assert p[0] == pytest.approx(10_000.0)
    assert p[2] == pytest.approx(-(10_000.0**2) / (2 * EARTH_RADIUS_M))  # 7.85 m drop
    assert p[2] == pytest.approx(-7.848, abs=1e-3)
    flat = map_to_render(e0, n0 + 500.0, 90.0, pose, curvature=False)
    np.testing.assert_allclose(flat, [0.0, 500.0 / k, -10.0])
    pts = np.array([[e0 + 123.0, n0 - 4567.0, 12.0], [e0 - 8000.0, n0 + 10.0, 300.0]])
    back = render_to_map(map_to_render(pts[:, 0], pts[:, 1], pts[:, 2], pose), pose)
    np.testing.assert_allclose(back, pts, atol=1e-6)
