import cv2
import numpy as np
import pytest

from autoseg.geo.camera import FORWARD_LOOKING_MOUNT_WXYZ, CameraModel, CameraMount

DIST = (-0.28, 0.09, 0.0012, -0.0008, -0.01)


def test_project_matches_cv2():
    cam = CameraModel(640, 512, 520.0, 515.0, 321.3, 250.7, DIST)
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-0.6, 0.6, 500), rng.uniform(-0.5, 0.5, 500), np.ones(500)])
    pts *= rng.uniform(1, 100, (500, 1))
    uv, front = cam.project(pts)
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, cam.dist_coeffs)
    assert front.all()
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-8)


def test_project_behind_camera_is_nan():
    cam = CameraModel(64, 48, 50, 50, 31.5, 23.5)
    uv, front = cam.project(np.array([[0.0, 0.0, -1.0], [0.1, 0.0, 2.0]]))
    assert front.tolist() == [False, True]
    assert np.isnan(uv[0]).all()
    np.testing.assert_allclose(uv[1], [31.5 + 2.5, 23.5])


def test_pixel_rays_reproject_to_pixel_centres():
    cam = CameraModel(640, 512, 520.0, 515.0, 321.3, 250.7, DIST)
    rays = cam.pixel_rays()
    assert rays.shape == (512, 640, 3)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=2), 1.0, atol=1e-12)
    uv, _ = cam.project(rays.reshape(-1, 3))
    v, u = np.mgrid[0:512, 0:640]
    err = np.abs(uv - np.column_stack([u.ravel(), v.ravel()]))
    assert err.max() < 1e-6
    assert cam.pixel_rays() is rays  # cached


def test_pinhole_rays_are_analytic():
    cam = CameraModel(8, 6, 10.0, 12.0, 3.5, 2.5)
    r = cam.pixel_rays()
    d = np.array([(0 - 3.5) / 10.0, (5 - 2.5) / 12.0, 1.0])
    np.testing.assert_allclose(r[5, 0], d / np.linalg.norm(d))


def test_bad_camera_inputs():
    with pytest.raises(ValueError, match="5 coefficients"):
        CameraModel(10, 10, 5, 5, 5, 5, (0.1, 0.0))
    with pytest.raises(ValueError, match="positive"):
        CameraModel(10, 10, -5, 5, 5, 5)
    with pytest.raises(ValueError, match="norm"):
        CameraMount((1.0, 0.1, 0.0, 0.0))


def test_forward_mount_axes():
    m = CameraMount(FORWARD_LOOKING_MOUNT_WXYZ, (0.1, 0.0, 0.2))
    np.testing.assert_allclose(m.R_body_cam @ [0, 0, 1], [1, 0, 0], atol=1e-12)  # optical axis
    np.testing.assert_allclose(m.R_body_cam @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # image right
    np.testing.assert_allclose(m.R_body_cam @ [0, 1, 0], [0, 0, 1], atol=1e-12)  # image down
