"""Cityscapes export read back with torchvision's Cityscapes dataset (images, labelIds, colour)."""

from __future__ import annotations

import json

import numpy as np
from torchvision.datasets import Cityscapes

from autoseg import classes
from autoseg.exports._run import class_pixel_counts, read_run, thermal8
from autoseg.exports.cityscapes import export_cityscapes


def test_cityscapes_reads_back_with_torchvision(tiny_run, tmp_path):
    out, written = tiny_run
    dest = export_cityscapes(out, tmp_path / "cs", ratios="1,0,0")
    scheme = classes.scheme("cm6")
    run = read_run(out)
    ds = Cityscapes(str(dest), split="train", mode="fine", target_type=["semantic", "color"])
    assert len(ds) == 4
    for i, name in enumerate(sorted(ds.images)):
        j = ds.images.index(name)
        image, (semantic, color) = ds[j]
        frame = run.frames[i]
        assert name.endswith(f"{frame.trajectory}/{frame.trajectory}_{frame.stem}_leftImg8bit.png")
        labels = written[frame.key]
        ids = np.asarray(semantic)
        assert ids.dtype == np.uint8
        assert np.array_equal(ids, labels)
        assert class_pixel_counts(ids) == class_pixel_counts(labels)
        rgb = np.asarray(color.convert("RGB"))
        assert np.array_equal(rgb, scheme.color_table()[labels])
        grey = np.asarray(image.convert("L"))
        assert np.array_equal(grey, thermal8(frame.thermal))  # the labelling's preprocessing
    assert not (dest / "leftImg8bit" / "val").exists()  # ratios 1,0,0: all in train
    meta = json.loads((dest / "classes.json").read_text())
    assert [c["name"] for c in meta["classes"]] == list(scheme.names)
    assert meta["ignore_id"] == 255


def test_cityscapes_split_folders_follow_split_files(tiny_run, tmp_path):
    out, written = tiny_run
    stems = sorted(written)
    traj = stems[0].split("/")[0]
    (tmp_path / "train.txt").write_text(f"{stems[0]}\n{stems[1]}\n")
    (tmp_path / "val.txt").write_text(
        f"# a CART-style frame path\nsite/{traj}/ir/{stems[2].split('/')[1]}.png,1\n"
    )
    dest = export_cityscapes(
        out,
        tmp_path / "cs",
        split_files={"train": tmp_path / "train.txt", "val": tmp_path / "val.txt"},
    )
    train = Cityscapes(str(dest), split="train", mode="fine", target_type="semantic")
    val = Cityscapes(str(dest), split="val", mode="fine", target_type="semantic")
    assert len(train) == 2 and len(val) == 1
    assert not (dest / "leftImg8bit" / "test").exists()  # the 4th frame is in no split
    assert np.array_equal(np.asarray(val[0][1]), written[stems[2]])
    assert (dest / "splits" / "val.txt").read_text() == f"{stems[2]}\n"
