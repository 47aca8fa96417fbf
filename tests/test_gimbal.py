"""Gimballed cameras: ``gimbal.csv`` replaces the fixed mount rotation (docs/conventions.md)."""

import shutil
from dataclasses import replace

import numpy as np
import pytest

from autoseg import classes
from autoseg.campaign import load_campaign, read_gimbal_log
from autoseg.config import CampaignError
from autoseg.geo.pose import camera_poses
from autoseg.geo.rotations import quat_from_euler_zyx, quat_multiply, quat_to_matrix
from autoseg.importers.cart import Q_FRD_CV
from autoseg.pipeline import LabelSettings, camera_from_config, campaign_labeler, frame_poses
from autoseg.site import campaign_map_frame, load_prepared_terrain, prepare_terrain


def _write_gimbal(path, t, q):
    rows = ["timestamp,qw,qx,qy,qz"]
    rows += [",".join(repr(float(v)) for v in (ti, *qi)) for ti, qi in zip(t, q, strict=True)]
    path.write_text("\n".join(rows) + "\n")


@pytest.fixture(scope="module")
def setup(tiny_campaign, tmp_path_factory):
    root = tmp_path_factory.mktemp("gimbal") / "campaign"
    shutil.copytree(tiny_campaign, root)
    camp = load_campaign(root)
    terrain, meta = load_prepared_terrain(prepare_terrain(camp, tmp_path_factory.mktemp("cache")))
    return root, camp, terrain, meta


def _project(camp, traj, terrain, meta):
    poses = frame_poses(camp, traj, traj.frames, terrain)
    settings = LabelSettings(refiner="none")
    with campaign_labeler(camp, terrain, meta["landcover_scheme"], settings) as labeler:
        return [labeler.project(p)[0] for p in poses], poses


def test_gimbal_holding_the_mount_labels_byte_identically(setup, tmp_path):
    root, camp, terrain, meta = setup
    traj = camp.trajectories[0]
    plain, plain_poses = _project(camp, traj, terrain, meta)
    assert all(p.q_body_cam is None for p in plain_poses)
    q_mount = np.asarray(camp.config.camera.mount.quaternion_wxyz)
    t = traj.poses.t
    _write_gimbal(tmp_path / "gimbal.csv", t, np.tile(q_mount, (len(t), 1)))
    gimballed = replace(traj, gimbal=read_gimbal_log(tmp_path / "gimbal.csv", "body"))
    labels, poses = _project(camp, gimballed, terrain, meta)
    assert all(p.q_body_cam is not None for p in poses)
    assert len(labels) == len(plain) == 4
    for a, b in zip(labels, plain, strict=True):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()


def test_ned_gimbal_of_body_times_mount_gives_the_same_camera_poses(setup, tmp_path):
    root, camp, terrain, _ = setup
    ned = tmp_path / "campaign"
    shutil.copytree(root, ned)
    with open(ned / "campaign.yaml", "a") as f:
        f.write("gimbal:\n  frame: ned\n")
    traj_dir = ned / "trajectories" / camp.trajectories[0].id
    log = camp.trajectories[0].poses
    q_mount = np.asarray(camp.config.camera.mount.quaternion_wxyz)
    _write_gimbal(traj_dir / "gimbal.csv", log.t, quat_multiply(log.q, q_mount))
    gcamp = load_campaign(ned)
    assert gcamp.config.gimbal.frame == "ned"
    gtraj = gcamp.trajectories[0]
    assert gtraj.gimbal is not None and gtraj.gimbal.frame == "ned"
    assert [f.stem for f in gtraj.frames] == [f.stem for f in camp.trajectories[0].frames]
    _, mount = camera_from_config(camp.config)
    frame = campaign_map_frame(camp)

    def cams(c, tr):
        poses = frame_poses(c, tr, tr.frames, terrain)
        g = None if poses[0].q_body_cam is None else np.stack([p.q_body_cam for p in poses])
        return camera_poses(
            np.array([p.lat for p in poses]),
            np.array([p.lon for p in poses]),
            np.array([p.height for p in poses]),
            np.stack([p.q_ned_body for p in poses]),
            mount,
            frame,
            q_body_cam=g,
        )

    fixed, gimballed = cams(camp, camp.trajectories[0]), cams(gcamp, gtraj)
    assert len(fixed) == 4
    for a, b in zip(fixed, gimballed, strict=True):
        np.testing.assert_allclose(b.R_render_cam, a.R_render_cam, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.position_map, a.position_map, rtol=0, atol=1e-9)


def _horizon_row(labels: np.ndarray, sky: int) -> float:
    """Median over columns of the first row below the sky (sub-pixel: rows of sky counted)."""
    return float(np.median((labels == sky).sum(axis=0)))


def test_gimbal_pitch_of_10_degrees_moves_the_horizon_by_f_tan_10(setup, tmp_path):
    root, camp, terrain, meta = setup
    traj = camp.trajectories[0]
    cam = camp.config.camera
    sky = classes.scheme("cm6").id_of("sky")
    yaw = np.array(
        [
            np.arctan2(r[1, 0], r[0, 0])  # heading of the body x axis in NED
            for r in quat_to_matrix(traj.poses.q)
        ]
    )
    rows = {}
    for pitch in (0.0, 10.0):
        q = [
            quat_multiply(quat_from_euler_zyx(y, np.deg2rad(pitch), 0.0), np.asarray(Q_FRD_CV))
            for y in yaw
        ]
        path = tmp_path / f"gimbal_{pitch:g}.csv"
        _write_gimbal(path, traj.poses.t, q)
        labels, _ = _project(
            camp, replace(traj, gimbal=read_gimbal_log(path, "ned")), terrain, meta
        )
        rows[pitch] = np.array([_horizon_row(lab, sky) for lab in labels])
    # level camera: the horizon (far terrain edge, a degree or two below level) sits near cy
    assert np.all(np.abs(rows[0.0] - cam.cy) < 0.1 * cam.height)
    # pitched up by 10 degrees, the sky fills f tan(10 deg) more rows
    shift = rows[10.0] - rows[0.0]
    np.testing.assert_allclose(shift, cam.fy * np.tan(np.deg2rad(10.0)), atol=1.0)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("0,1,0,0,0\n1,0.5,0.5,0.5,0.6\n", ":3: quaternion (qw, qx, qy, qz)"),
        ("0,1,0,0,0\n0,1,0,0,0\n", ":3: timestamp 0.0 does not increase after 0.0"),
        ("0,1,0,0,0\n\n1,nan,0,0,0\n", ":4: column `qw` is not a finite number"),
        ("0,1,0,0,0\n1,1,0,zero,0\n", ":3: column `qy` is not a finite number"),
        ("0,1,0,0,0\n", "needs at least two gimbal samples"),
    ],
)
def test_gimbal_log_errors_name_file_and_line(tmp_path, body, message):
    path = tmp_path / "gimbal.csv"
    path.write_text("timestamp,qw,qx,qy,qz\n" + body)
    with pytest.raises(CampaignError) as err:
        read_gimbal_log(path)
    assert str(path) in str(err.value) and message in str(err.value)


def test_gimbal_log_missing_column_and_unknown_frame(tmp_path):
    path = tmp_path / "gimbal.csv"
    path.write_text("timestamp,qw,qx,qy\n0,1,0,0\n1,1,0,0\n")
    with pytest.raises(CampaignError, match=r"gimbal.csv:1: missing column\(s\) \['qz'\]"):
        read_gimbal_log(path)
    with pytest.raises(ValueError, match="not one of"):
        read_gimbal_log(path, "enu")


def test_frames_outside_the_gimbal_log_are_skipped_with_the_reason(setup, tmp_path):
    root, camp, _, _ = setup
    short = tmp_path / "campaign"
    shutil.copytree(root, short)
    traj = camp.trajectories[0]
    times = [f.timestamp + traj.time_offset_s for f in traj.frames]
    stop = 0.5 * (times[1] + times[2])  # covers the first two frames only
    _write_gimbal(
        short / "trajectories" / traj.id / "gimbal.csv",
        [times[0] - 1.0, stop],
        [camp.config.camera.mount.quaternion_wxyz] * 2,
    )
    loaded = load_campaign(short).trajectories[0]
    assert [f.stem for f in loaded.frames] == [f.stem for f in traj.frames[:2]]
    reasons = [s.reason for s in loaded.skipped[-2:]]
    assert all("outside the gimbal log gimbal.csv span" in r for r in reasons)


def test_config_gimbal_frame_is_validated():
    from autoseg.config import GimbalConfig

    assert GimbalConfig().frame == "body"
    with pytest.raises(ValueError):
        GimbalConfig(frame="enu")


def test_gimbal_replaces_the_mount_rotation_but_keeps_its_translation():
    from autoseg.geo.camera import CameraMount
    from autoseg.geo.utm import MapFrame

    frame = MapFrame("EPSG:32611")
    mount = CameraMount((0.5, 0.5, 0.5, 0.5), (0.3, -0.1, 0.2))
    q_body = quat_from_euler_zyx(0.4, -0.1, 0.05)
    gimbal = quat_multiply(quat_from_euler_zyx(0.0, np.deg2rad(-30.0), 0.0), Q_FRD_CV)
    args = ([36.1], [-115.2], [900.0], q_body[None], mount, frame)
    fixed = camera_poses(*args)[0]
    turned = camera_poses(*args, q_body_cam=gimbal[None])[0]
    np.testing.assert_array_equal(turned.position_map, fixed.position_map)
    r_ned_body = quat_to_matrix(q_body)
    # the optical axis: body -> pitched 30 degrees down from the body's x axis
    axis_ned = r_ned_body @ quat_to_matrix(gimbal) @ [0.0, 0.0, 1.0]
    assert np.degrees(np.arcsin(axis_ned @ (r_ned_body @ [0.0, 0.0, 1.0]))) == pytest.approx(30.0)
    assert not np.allclose(turned.R_render_cam, fixed.R_render_cam, atol=1e-3)
    with pytest.raises(ValueError, match="one rotation per sample"):
        camera_poses(*args, q_body_cam=np.tile(gimbal, (2, 1)))
    with pytest.raises(ValueError, match="norm"):
        camera_poses(*args, q_body_cam=2 * gimbal[None])


def test_manifest_hash_covers_gimbal_csv(setup, tmp_path):
    from autoseg.campaign import manifest_hash

    root, camp, _, _ = setup
    copy = tmp_path / "campaign"
    shutil.copytree(root, copy)
    before = manifest_hash(copy)
    traj = camp.trajectories[0]
    q = [camp.config.camera.mount.quaternion_wxyz] * len(traj.poses.t)
    _write_gimbal(copy / "trajectories" / traj.id / "gimbal.csv", traj.poses.t, q)
    assert manifest_hash(copy) != before
