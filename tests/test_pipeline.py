import json
import shutil
import threading

import numpy as np
import pytest

from autoseg.campaign import load_campaign
from autoseg.layout import OutputLayout
from autoseg.outputs import read_label_png
from autoseg.pipeline import (
    LabelerCache,
    LabelSettings,
    camera_from_config,
    campaign_labeler,
    frame_poses,
    label_frames,
)
from autoseg.site import load_prepared_terrain, prepare_terrain


@pytest.fixture(scope="module")
def setup(tiny_campaign, tmp_path_factory):
    campaign = tmp_path_factory.mktemp("pipeline") / "campaign"
    shutil.copytree(tiny_campaign, campaign)  # the tests below damage a frame
    camp = load_campaign(campaign)
    terrain, meta = load_prepared_terrain(prepare_terrain(camp, tmp_path_factory.mktemp("cache")))
    camera, mount = camera_from_config(camp.config)
    traj = camp.trajectories[0]
    poses = frame_poses(camp, traj, traj.frames, terrain)

    def make(refiner="slic", class_set="cm6"):
        return campaign_labeler(
            camp,
            terrain,
            meta["landcover_scheme"],
            LabelSettings(refiner=refiner, class_set=class_set),
        )

    return camp, traj, poses, make


@pytest.fixture(scope="module")
def unrefined(setup):
    """One ``refiner="none"`` labeler for the tests below (a labeler labels frame after frame)."""
    with setup[3]("none") as labeler:
        yield labeler


def test_label_frame_shapes_classes_and_timings(setup):
    camp, traj, poses, make = setup
    from autoseg import thermal

    with make("slic", "cm3") as labeler:
        result = labeler.label(thermal.read_frame(traj.frames[0].path), poses[0])
    assert result.projected.shape == result.refined.shape == (128, 160)
    assert set(np.unique(result.projected)) <= {0, 1, 2, 255}
    assert (result.projected == 2).any()  # sky at the top of an oblique frame
    assert result.thermal8.dtype == np.uint8
    assert {"mesh_s", "render_s", "preprocess_s", "refine_s", "total_s"} <= set(result.timings)


def test_wrong_frame_size_is_explained(setup, unrefined):
    poses = setup[2]
    with pytest.raises(ValueError, match="camera in campaign.yaml is 160x128"):
        unrefined.label(np.zeros((100, 100), np.uint16), poses[0])


def test_rerun_over_an_old_out_reuses_the_records_left_in_frames(setup, unrefined, tmp_path):
    """An OUT written before the rename (records in ``<trajectory>/frames/``) keeps its frames."""
    camp, traj, poses, _ = setup
    layout = OutputLayout(tmp_path)
    lut = camp.config.labels.lookup_table("cm6")
    frames, frame_poses_ = traj.frames[:2], poses[:2]
    labeler = unrefined
    first = label_frames(
        labeler, traj.id, frames, frame_poses_, layout, truth_lut=lut, fingerprint="a"
    )
    records = layout.record(traj.id, frames[0].stem).parent
    assert records == tmp_path / traj.id / "records"
    old = tmp_path / traj.id / "frames"
    records.rename(old)  # the layout of the older versions
    assert layout.legacy_record(traj.id, frames[1].stem).is_file()
    again = label_frames(
        labeler, traj.id, frames, frame_poses_, layout, truth_lut=lut, fingerprint="a"
    )
    assert [o.status for o in first] == ["done", "done"]
    assert [o.status for o in again] == ["reused", "reused"]
    assert [o.confusion_refined for o in again] == [o.confusion_refined for o in first]
    assert [o.pose for o in again] == [o.pose for o in first]
    assert not old.exists()  # moved, the emptied folder removed
    assert sorted(p.name for p in records.iterdir()) == sorted(f"{f.stem}.json" for f in frames)


def test_label_frames_writes_reuses_and_isolates_failures(setup, unrefined, tmp_path):
    camp, traj, poses, _ = setup
    layout = OutputLayout(tmp_path)
    lut = camp.config.labels.lookup_table("cm6")
    labeler = unrefined
    outcomes = label_frames(
        labeler, traj.id, traj.frames, poses, layout, truth_lut=lut, fingerprint="a"
    )
    assert [o.status for o in outcomes] == ["done"] * len(traj.frames)
    first = outcomes[0]
    assert np.asarray(first.confusion_projected).shape == (6, 7)
    # 'none' refinement: refined labels equal the projection
    stem = traj.frames[0].stem
    np.testing.assert_array_equal(
        read_label_png(layout.labels(traj.id, stem)),
        read_label_png(layout.projected(traj.id, stem)),
    )
    # rerun with the same fingerprint reuses everything; a changed fingerprint redoes
    again = label_frames(
        labeler, traj.id, traj.frames, poses, layout, truth_lut=lut, fingerprint="a"
    )
    assert {o.status for o in again} == {"reused"}
    assert again[0].confusion_projected == first.confusion_projected
    # a frame whose record is damaged or whose outputs are gone is redone
    layout.record(traj.id, stem).write_text("{not json")
    layout.overlay(traj.id, traj.frames[1].stem).unlink()
    third = label_frames(
        labeler, traj.id, traj.frames, poses, layout, truth_lut=lut, fingerprint="a"
    )
    assert [o.status for o in third][:3] == ["done", "done", "reused"]
    # a broken frame fails alone
    traj.frames[2].path.write_bytes(b"garbage")
    fourth = label_frames(
        labeler, traj.id, traj.frames, poses, layout, truth_lut=lut, fingerprint="b"
    )
    statuses = [o.status for o in fourth]
    assert statuses.count("failed") == 1 and statuses[2] == "failed"
    assert str(traj.frames[2].path) in fourth[2].reason
    assert json.loads(layout.record(traj.id, traj.frames[3].stem).read_text())["fingerprint"] == "b"


def test_labeler_cache_is_per_thread_and_per_key():
    built = []

    class Fake:
        def __init__(self, key):
            self.key, self.closed = key, False
            built.append(self)

        def close(self):
            self.closed = True

    cache = LabelerCache()
    a = cache.get("k1", lambda: Fake("k1"))
    assert cache.get("k1", lambda: Fake("x")) is a
    other = []
    t = threading.Thread(target=lambda: other.append(cache.get("k1", lambda: Fake("k1-thread"))))
    t.start()
    t.join()
    assert other[0] is not a and other[0].key == "k1-thread"
    b = cache.get("k2", lambda: Fake("k2"))
    assert b.key == "k2" and a.closed and not b.closed


def test_settings_fingerprint_changes_with_settings():
    a = LabelSettings("slic", "cm6").fingerprint()
    assert a == LabelSettings("slic", "cm6").fingerprint()
    assert (
        a
        != LabelSettings("slic", "cm5").fingerprint()
        != LabelSettings("felzenszwalb", "cm6").fingerprint()
    )
    assert a != LabelSettings("slic", "cm6", {"n_segments": 200}).fingerprint()


def test_settings_fingerprint_follows_shipped_models_and_option_files(tmp_path, monkeypatch):
    import autoseg.pipeline.settings as settings_module

    preset = tmp_path / "mine.yaml"
    preset.write_text("iterations: 5\n")
    mine = LabelSettings("crf", "cm6", {"preset": str(preset)})
    before = mine.fingerprint()
    assert mine.fingerprint() == before
    # the same path with other contents is another setting (an edited preset relabels)
    preset.write_text("iterations: 8\n")
    assert mine.fingerprint() != before
    # a package upgrade that changes a shipped preset or the confidence model does too
    plain = LabelSettings("crf", "cm6").fingerprint()
    digest = settings_module.shipped_models_digest()
    assert len(digest) == 64
    monkeypatch.setattr(settings_module, "shipped_models_digest", lambda: "0" * 64)
    assert LabelSettings("crf", "cm6").fingerprint() != plain


def test_labeler_keeps_the_sky_and_terrain_apart_and_says_which_refiner(setup):
    camp, traj, poses, make = setup
    from autoseg import thermal
    from autoseg.refine.regions import horizon_band

    sky = 5  # CM-6
    with make("slic") as labeler:
        assert (labeler.choice.name, labeler.choice.requested) == ("slic", "slic")
        for frame, pose in list(zip(traj.frames, poses, strict=True))[:2]:
            result = labeler.label(thermal.read_frame(frame.path), pose)
            in_sky = result.regions == 1
            assert in_sky.any() and (result.projected[in_sky] == sky).all()
            width = labeler.protection.horizon_band_sigmas * labeler.attitude_px
            assert 3 < width < 30  # pixels: 3 sigmas of 0.5 deg at this camera's focal length
            band = horizon_band(result.regions, width)
            assert (result.refined[in_sky & ~band] == sky).all()
            assert not (result.refined[~in_sky & ~band] == sky).any()
            assert result.purity is not None and np.nanmax(result.purity) <= 1.0
            assert result.depth.shape == result.refined.shape and (result.depth > 0).any()
    with make("auto") as labeler:
        assert labeler.choice.requested == "auto" and labeler.choice.name == "crf"
        assert "no SAM checkpoint" in labeler.choice.reason


def test_confidence_maps_are_written_informative_and_ignore_below_blanks_labels(setup, tmp_path):
    camp, traj, poses, _ = setup
    from autoseg.outputs import read_png_gray

    terrain, meta = load_prepared_terrain(prepare_terrain(camp, tmp_path / "cache"))
    layout = OutputLayout(tmp_path / "out")
    lut = camp.config.labels.lookup_table("cm3")
    settings = LabelSettings(refiner="felzenszwalb", class_set="cm3", ignore_below=0.7)
    frames = traj.frames[:2]
    with campaign_labeler(camp, terrain, meta["landcover_scheme"], settings) as labeler:
        outcomes = label_frames(
            labeler, traj.id, frames, poses[:2], layout, truth_lut=lut, fingerprint="c"
        )
    assert [o.status for o in outcomes] == ["done", "done"]
    right, wrong = [], []
    for frame, o in zip(frames, outcomes, strict=True):
        conf = read_png_gray(layout.confidence(traj.id, frame.stem))
        labels = read_label_png(layout.labels(traj.id, frame.stem))
        projected = read_label_png(layout.projected(traj.id, frame.stem))
        assert conf.shape == labels.shape == (128, 160)
        low = conf < 0.7 * 255
        assert low.any() and (~low).any()
        assert (labels[low] == 255).all() and (labels[~low] != 255).all()
        hist = np.asarray(o.confidence_histogram)
        truth = lut[read_label_png(frame.label_path)]
        filled = (projected == 255) & (labels != 255) & (truth != 255)
        if filled.sum() >= 20:  # labels the vote gave where the projection knew nothing
            # are not more confident than they are right (calibrated within 0.1)
            assert conf[filled].mean() / 255 <= (labels == truth)[filled].mean() + 0.1
        assert hist.shape == (256, 2) and hist.sum() == (truth != 255).sum()
        assert "confidence_s" in o.timings
        right.append(hist[:, 1])
        wrong.append(hist[:, 0])
    right, wrong = np.sum(right, axis=0), np.sum(wrong, axis=0)
    high = right[180:].sum() / max(right[180:].sum() + wrong[180:].sum(), 1)
    lowacc = right[:120].sum() / max(right[:120].sum() + wrong[:120].sum(), 1)
    assert high > lowacc + 0.2  # confident pixels are right far more often


def test_the_frame_record_holds_the_pose_it_was_labelled_with(setup, unrefined, tmp_path):
    camp, traj, poses, _ = setup
    layout = OutputLayout(tmp_path)
    frames = traj.frames[:2]
    labeler = unrefined
    first = label_frames(
        labeler, traj.id, frames, poses[:2], layout, truth_lut=None, fingerprint="p"
    )
    again = label_frames(
        labeler, traj.id, frames, poses[:2], layout, truth_lut=None, fingerprint="p"
    )
    assert [o.status for o in again] == ["reused", "reused"]  # a record with a pose is reused
    for frame, pose, outcome in zip(frames, poses[:2], first, strict=True):
        record = json.loads(layout.record(traj.id, frame.stem).read_text())["pose"]
        assert record == outcome.pose
        assert record["time"] == frame.timestamp
        assert (record["lat"], record["lon"], record["alt"]) == (pose.lat, pose.lon, pose.height)
        np.testing.assert_allclose(record["q_ned_body"], pose.q_ned_body)
        assert abs(np.linalg.norm(record["q_ned_body"]) - 1) < 1e-9
        assert record["q_body_cam"] is None  # the tiny campaign has no gimbal.csv
    assert poses[0].lat != poses[1].lat or poses[0].lon != poses[1].lon  # each frame its own
    assert again[1].pose == first[1].pose
