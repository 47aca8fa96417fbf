"""Dataset manifest: deterministic split by trajectory, or split files (ours and CART's)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from autoseg import classes
from autoseg.exports import ExportError
from autoseg.exports._run import read_run
from autoseg.exports.manifest import export_manifest, split_trajectories
from autoseg.outputs import read_label_png, write_json, write_label_png


@pytest.fixture
def ten_trajectories(tmp_path):
    """A run folder with 10 trajectories x 3 frames (no campaign)."""
    out = tmp_path / "out"
    scheme = classes.scheme("cm3")
    for t in range(10):
        for s in range(3):
            labels = np.full((8, 10), scheme.ids[(t + s) % len(scheme.ids)], dtype=np.uint8)
            write_label_png(out / f"traj{t:02d}" / "labels" / f"{s:06d}.png", labels, scheme)
    write_json(
        out / "run.json", {"campaign": str(tmp_path / "gone"), "settings": {"class_set": "cm3"}}
    )
    return out


def test_split_by_trajectory_is_deterministic_and_follows_the_ratios():
    names = [f"traj{i:02d}" for i in range(10)]
    a = split_trajectories(names, (0.7, 0.15, 0.15))
    assert a == split_trajectories(list(reversed(names)), (0.7, 0.15, 0.15))
    assert [list(a.values()).count(s) for s in ("train", "val", "test")] == [7, 2, 1]
    b = split_trajectories(names, (0.7, 0.15, 0.15), seed=1)
    assert a != b and sorted(a.values()) == sorted(b.values())
    assert [
        list(split_trajectories(names, (8, 1, 1)).values()).count(s)
        for s in ("train", "val", "test")
    ] == [8, 1, 1]
    assert split_trajectories(["only"]) == {"only": "train"}
    with pytest.raises(ExportError, match="three non-negative numbers"):
        split_trajectories(names, (1, -1, 0))


def test_manifest_lists_every_frame_with_its_split(ten_trajectories, tmp_path):
    dest = export_manifest(ten_trajectories, tmp_path / "m", ratios="0.6,0.2,0.2", seed=3)
    data = json.loads((dest / "manifest.json").read_text())
    assert data["class_set"] == "cm3" and data["campaign"] is None
    assert data["split"] == {"method": "trajectory-hash", "ratios": [0.6, 0.2, 0.2], "seed": 3}
    assert [len(data["trajectories"][s]) for s in ("train", "val", "test")] == [6, 2, 2]
    assert len(data["frames"]) == 30
    for f in data["frames"]:
        assert f["trajectory"] in data["trajectories"][f["split"]]  # a flight is in one split
        assert read_label_png(f["labels"]).shape == (8, 10)
    lines = {
        s: (dest / "splits" / f"{s}.txt").read_text().split() for s in ("train", "val", "test")
    }
    assert sum(map(len, lines.values())) == 30
    assert {ln.split("/")[0] for ln in lines["val"]} == set(data["trajectories"]["val"])


def test_manifest_from_split_files(ten_trajectories, tmp_path):
    (tmp_path / "train.txt").write_text("traj00\ntraj01\n")
    (tmp_path / "test.txt").write_text("KY/traj02/thermal/000001.png,extra\ntraj03/000000\n")
    dest = export_manifest(
        ten_trajectories,
        tmp_path / "m",
        split_files={"train": tmp_path / "train.txt", "test": tmp_path / "test.txt"},
    )
    data = json.loads((dest / "manifest.json").read_text())
    split = {f"{f['trajectory']}/{f['stem']}": f["split"] for f in data["frames"]}
    assert [k for k, v in split.items() if v == "test"] == ["traj02/000001", "traj03/000000"]
    assert sum(v == "train" for v in split.values()) == 6
    assert sum(v is None for v in split.values()) == 30 - 8
    (tmp_path / "val.txt").write_text("traj00/000002\n")
    run = read_run(ten_trajectories)
    with pytest.raises(ExportError, match="frame traj00/000002 is in split 'train' and in 'val'"):
        export_manifest(
            ten_trajectories,
            tmp_path / "m2",
            run=run,
            split_files={"train": tmp_path / "train.txt", "val": tmp_path / "val.txt"},
        )
    with pytest.raises(ExportError, match="unknown split names"):
        export_manifest(
            ten_trajectories, tmp_path / "m3", split_files={"dev": tmp_path / "val.txt"}
        )
