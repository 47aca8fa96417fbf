import numpy as np
import pytest
from affine import Affine

from autoseg.geo.camera import CameraModel, CameraMount
from autoseg.geo.pose import EARTH_RADIUS_M, camera_pose
from autoseg.geo.rotations import quat_from_euler_zyx
from autoseg.geo.utm import MapFrame
from autoseg.sources.base import GeoRaster
from autoseg.terrain import MeshSpec, SemanticTerrain, build_mesh, ring_radii

CRS = "EPSG:32611"
X0, Y1 = 500_000.0, 4_430_000.0


def plane_terrain(a=0.1, b=-0.2, c=50.0, lc_res=10.0, el_res=3.0, size_m=3000.0):
    nl = int(size_m / lc_res)
    ne = int(size_m / el_res)
    lc = (np.arange(nl)[None, :] % 7 + 10 * (np.arange(nl)[:, None] % 3)).astype(np.uint8)
    cc, rr = np.meshgrid(np.arange(ne), np.arange(ne))
    el = (c + a * (cc + 0.5) * el_res + b * (rr + 0.5) * el_res).astype(np.float32)
    return SemanticTerrain(
        lc, Affine(lc_res, 0, X0, 0, -lc_res, Y1), el, Affine(el_res, 0, X0, 0, -el_res, Y1), CRS
    )


def test_sample_height_bilinear_is_exact_on_a_plane():
    t = plane_terrain()
    rng = np.random.default_rng(1)
    e = X0 + rng.uniform(2, 2990, 1000)
    n = Y1 - rng.uniform(2, 2990, 1000)
    h = t.sample_height(e, n)
    np.testing.assert_allclose(h, 50.0 + 0.1 * (e - X0) - 0.2 * (Y1 - n), atol=2e-3)  # float32 DEM


def test_sample_height_nan_outside_and_near_nodata():
    t = plane_terrain()
    assert np.isnan(
        t.sample_height(np.array([X0 - 5, X0 + 3001]), np.array([Y1 - 10, Y1 - 10]))
    ).all()
    el = t.elevation.copy()
    el[100, 100] = np.nan
    t2 = SemanticTerrain(t.landcover, t.landcover_transform, el, t.elevation_transform, CRS)
    e = X0 + 100.5 * 3.0
    n = Y1 - 100.5 * 3.0
    assert np.isnan(t2.sample_height(e + 1.0, n - 1.0))
    assert np.isfinite(t2.sample_height(e + 10.0, n))


def test_sample_class_nearest_and_outside():
    t = plane_terrain()
    e = np.array([X0 + 0.1, X0 + 15.0, X0 + 29.99, X0 - 0.01, X0 + 5])
    n = np.array([Y1 - 0.1, Y1 - 15.0, Y1 - 25.0, Y1 - 5, Y1 + 0.01])
    np.testing.assert_array_equal(t.sample_class(e, n), [0, 11, 22, 255, 255])


def test_from_rasters_validates_crs_and_nodata():
    lc = GeoRaster(np.array([[[1, 0], [3, 4]]], np.uint8), Affine(10, 0, X0, 0, -10, Y1), CRS, 0)
    el = GeoRaster(
        np.array([[[1.0, -9999.0], [3.0, 4.0]]], np.float32),
        Affine(10, 0, X0, 0, -10, Y1),
        CRS,
        -9999.0,
    )
    t = SemanticTerrain.from_rasters(lc, el)
    assert t.landcover[0, 1] == 255 and np.isnan(t.elevation[0, 1])
    other = GeoRaster(el.data, el.transform, "EPSG:32612", None)
    with pytest.raises(ValueError, match="differs"):
        SemanticTerrain.from_rasters(lc, other)
    with pytest.raises(ValueError, match="uint8"):
        SemanticTerrain(np.zeros((2, 2), np.int32), lc.transform, el.data[0], el.transform, CRS)
    with pytest.raises(ValueError, match="north-up"):
        SemanticTerrain(lc.data[0], Affine(10, 1, X0, 0, -10, Y1), el.data[0], el.transform, CRS)


def test_ring_radii_geometric():
    r = ring_radii(3.0, 10_000.0, 250)
    assert r[0] == 0 and r[-1] == pytest.approx(10_000.0)
    dr = np.diff(r)
    assert dr[0] == pytest.approx(3.0, rel=1e-6)
    np.testing.assert_allclose(dr[1:] / dr[:-1], dr[1] / dr[0], rtol=1e-9)
    np.testing.assert_allclose(ring_radii(10.0, 100.0, 11), np.arange(11) * 10.0)


def _pose(t, ypr_deg, h=200.0):
    frame = MapFrame(CRS)
    lat, lon = frame.to_geographic(X0 + 1500.0, Y1 - 1500.0)
    return camera_pose(
        float(lat),
        float(lon),
        h,
        quat_from_euler_zyx(*np.radians(ypr_deg)),
        CameraMount((0.5, 0.5, 0.5, 0.5)),
        frame,
    )


def test_build_mesh_geometry_classes_and_static_faces():
    t = plane_terrain()
    cam = CameraModel(640, 512, 500.0, 500.0, 319.5, 255.5)
    pose = _pose(t, (30.0, -30.0, 0.0))
    spec = MeshSpec(forward_m=1000.0, lateral_m=800.0)
    m = build_mesh(t, pose, cam, spec)
    assert m.vertices.shape == (250 * 201, 3) and m.vertices.dtype == np.float32
    assert m.faces.shape == (249 * 200 * 2, 3) and m.faces.dtype == np.int32
    assert m.face_class.shape == (m.faces.shape[0],) and m.face_class.dtype == np.uint8
    assert m.near_spacing == pytest.approx(3.0)  # the finer raster (DEM 3 m)
    # heights: vertices lie on the plane, minus the curvature drop, relative to the camera
    e = pose.easting + pose.scale_factor * m.vertices[:, 0].astype(float)
    n = pose.northing + pose.scale_factor * m.vertices[:, 1].astype(float)
    d2 = m.vertices[:, 0].astype(float) ** 2 + m.vertices[:, 1].astype(float) ** 2
    expect = 50.0 + 0.1 * (e - X0) - 0.2 * (Y1 - n) - pose.height - d2 / (2 * EARTH_RADIUS_M)
    known = m.vertex_known
    assert known.mean() > 0.5
    np.testing.assert_allclose(m.vertices[known, 2], expect[known], atol=0.05)
    # face classes: known faces carry raster ids, faces with an unknown vertex are 255
    f_known = known[m.faces].all(axis=1)
    assert np.all(m.face_class[~f_known] == 255)
    assert set(np.unique(m.face_class[f_known])) <= set(np.unique(t.landcover)) | {255}
    # static index buffer
    m2 = build_mesh(t, _pose(t, (80.0, -20.0, 5.0)), cam, spec)
    assert m2.faces is m.faces
    # window: nothing beyond forward/lateral limits in the heading frame
    axis = pose.optical_axis_render[:2] / np.linalg.norm(pose.optical_axis_render[:2])
    along = m.vertices[:, :2] @ axis
    across = m.vertices[:, :2] @ np.array([-axis[1], axis[0]])
    assert along.max() <= 1000.0 + 1e-3 and np.abs(across).max() <= 400.0 + 1e-3


def test_straight_down_view_gets_full_circle():
    t = plane_terrain()
    cam = CameraModel(320, 256, 300.0, 300.0, 159.5, 127.5)
    m = build_mesh(t, _pose(t, (0.0, -90.0, 0.0)), cam, MeshSpec(forward_m=500.0, lateral_m=500.0))
    az = np.arctan2(m.vertices[:, 1], m.vertices[:, 0])
    hist = np.histogram(
        az[np.hypot(m.vertices[:, 0], m.vertices[:, 1]) > 1], bins=12, range=(-np.pi, np.pi)
    )[0]
    assert np.all(hist > 0)


def test_mesh_spec_validation():
    with pytest.raises(ValueError):
        MeshSpec(forward_m=-1)
    with pytest.raises(ValueError):
        MeshSpec(n_range=2)


def test_known_class_marks_unknown_elevation_and_extent():
    t = plane_terrain(el_res=30.0, size_m=1500.0)  # DEM covers only the north-west half
    lc = np.zeros((300, 300), np.uint8)
    t1 = SemanticTerrain(lc, Affine(10, 0, X0, 0, -10, Y1), t.elevation, t.elevation_transform, CRS)
    k1 = t1.known_class
    assert (k1[:150, :150] == 0).all() and (k1[150:, :] == 255).all() and (k1[:, 150:] == 255).all()
    el = t.elevation.copy()
    el[:10, :10] = np.nan
    t2 = SemanticTerrain(lc, Affine(10, 0, X0, 0, -10, Y1), el, t.elevation_transform, CRS)
    k2 = t2.known_class
    assert (
        (k2[:29, :29] == 255).all() and (k2[40:150, 40:150] == 0).all() and (k2[150:] == 255).all()
    )
    np.testing.assert_array_equal(
        t2.sample_known_class(np.array([X0 + 5.0, X0 + 505.0]), np.array([Y1 - 5.0, Y1 - 505.0])),
        [255, 0],
    )


def test_height_range_blocks():
    t = plane_terrain(a=0.1, b=0.0, c=50.0)  # height grows eastwards: 50 .. 350 m
    lo, hi = t.height_range(X0 + 1000.0, Y1 - 2000.0, X0 + 1500.0, Y1 - 1000.0)
    assert lo <= 50.0 + 0.1 * 1000.0 and hi >= 50.0 + 0.1 * 1500.0
    assert hi - lo < 0.1 * 500.0 + 2 * 0.1 * 64 * 3.0 + 1.0  # block-conservative, not global
    assert np.isnan(t.height_range(X0 - 900.0, Y1 - 100.0, X0 - 10.0, Y1 - 10.0)[0])


def detail_terrain(el=None):
    """Base: 10 m ids 0-6 x 10-30 (plane_terrain); detail: 1 m ids 100/101 over a 200 m box."""
    t = plane_terrain()
    detail = np.full((200, 200), 100, np.uint8)
    detail[:, 100:] = 101
    detail[50:60, 50:60] = 255  # a hole of nodata inside the footprint
    dt = Affine(1.0, 0, X0 + 500.0, 0, -1.0, Y1 - 700.0)
    return SemanticTerrain(
        t.landcover,
        t.landcover_transform,
        t.elevation if el is None else el,
        t.elevation_transform,
        CRS,
        detail,
        dt,
    )


def test_detail_layer_wins_inside_its_footprint_base_outside():
    t = detail_terrain()
    base = plane_terrain()
    e = np.array([X0 + 510.5, X0 + 650.5, X0 + 555.5, X0 + 499.5, X0 + 700.5, X0 + 10.0, X0 - 1])
    n = np.array([Y1 - 710.5, Y1 - 890.5, Y1 - 755.5, Y1 - 710.0, Y1 - 710.0, Y1 - 10.0, Y1 - 1])
    got = t.sample_class(e, n)
    # detail (left, right half), hole -> base, just west / east of the box -> base, far -> base
    expect_base = base.sample_class(e, n)
    np.testing.assert_array_equal(got[:2], [100, 101])
    np.testing.assert_array_equal(got[2:], expect_base[2:])
    assert got[-1] == 255 and (got[:-1] != 255).all()  # unknown only where the base is unknown
    np.testing.assert_array_equal(t.sample_known_class(e, n), got)


def test_detail_layer_known_follows_the_elevation():
    base = plane_terrain()
    el = base.elevation.copy()
    el[230:260, 160:200] = np.nan  # DEM hole over the detail box's west part (3 m pixels)
    t = detail_terrain(el)
    kd = t.known_detail
    assert kd.shape == t.detail.shape and kd.dtype == np.uint8
    # detail pixel (row 20, col 20) is at E = X0 + 520.5, N = Y1 - 720.5 -> DEM row 240, col 173
    assert kd[20, 20] == 255 and kd[150, 150] == 101
    e, n = np.array([X0 + 520.5, X0 + 650.5]), np.array([Y1 - 720.5, Y1 - 850.5])
    np.testing.assert_array_equal(t.sample_known_class(e, n), [255, 101])
    assert t.known_class[72, 52] == 255  # the base agrees that the height is unknown there


def test_detail_layer_validation():
    t = plane_terrain()
    args = (t.landcover, t.landcover_transform, t.elevation, t.elevation_transform, CRS)
    with pytest.raises(ValueError, match="both detail and detail_transform"):
        SemanticTerrain(*args, np.zeros((4, 4), np.uint8), None)
    with pytest.raises(ValueError, match="detail land cover must be a uint8"):
        SemanticTerrain(*args, np.zeros((4, 4), np.int16), Affine(1, 0, X0, 0, -1, Y1))
    with pytest.raises(ValueError, match="north-up"):
        SemanticTerrain(*args, np.zeros((4, 4), np.uint8), Affine(1, 0, X0, 0, 1, Y1))
    lc = GeoRaster(t.landcover[None], t.landcover_transform, CRS, None)
    el = GeoRaster(t.elevation[None], t.elevation_transform, CRS, None)
    det = GeoRaster(np.array([[[0, 7]]], np.uint8), Affine(1, 0, X0, 0, -1, Y1), CRS, 7)
    td = SemanticTerrain.from_rasters(lc, el, det)
    assert td.has_detail and td.detail.tolist() == [[0, 255]]
    with pytest.raises(ValueError, match="detail land cover CRS"):
        SemanticTerrain.from_rasters(lc, el, GeoRaster(det.data, det.transform, "EPSG:32612", 7))
