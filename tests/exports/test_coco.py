"""COCO export read back with pycocotools: instance RLE masks and panoptic PNGs vs the labels."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO

from autoseg import classes
from autoseg.exports import ExportError, export
from autoseg.exports._run import class_pixel_counts
from autoseg.exports.coco import export_coco, panoptic_ids, panoptic_rgb


def test_panoptic_rgb_round_trip():
    ids = np.array([[0, 1, 255], [256, 65535, 70000]], dtype=np.uint32)
    assert np.array_equal(panoptic_ids(panoptic_rgb(ids)), ids)
    assert panoptic_rgb(ids)[1, 0].tolist() == [0, 1, 0]


def test_coco_reads_back_with_pycocotools(tiny_run, tmp_path):
    out, written = tiny_run
    dest = export_coco(out, tmp_path / "coco")
    scheme = classes.scheme("cm6")

    coco = COCO(str(dest / "instances.json"))
    cats = {c["id"]: c for c in coco.loadCats(coco.getCatIds())}
    assert sorted(c["autoseg_id"] for c in cats.values()) == list(scheme.ids)
    assert {c["name"] for c in cats.values()} == set(scheme.names)
    assert len(coco.getImgIds()) == len(written) == 4
    for image in coco.loadImgs(coco.getImgIds()):
        key = f"{image['autoseg_trajectory']}/{image['autoseg_stem']}"
        labels = written[key]
        anns = coco.loadAnns(coco.getAnnIds(imgIds=image["id"]))
        assert len(anns) == len(scheme.ids)  # every class once, no annotation for 255
        rebuilt = np.full(labels.shape, 255, dtype=np.uint8)
        for ann in anns:
            m = mask_utils.decode(ann["segmentation"])
            assert m.sum() == ann["area"] == mask_utils.area(ann["segmentation"])
            assert not (rebuilt[m > 0] != 255).any()  # masks do not overlap
            rebuilt[m > 0] = cats[ann["category_id"]]["autoseg_id"]
            assert np.array_equal(coco.annToMask(ann), m)
        assert np.array_equal(rebuilt, labels)
        assert class_pixel_counts(rebuilt) == class_pixel_counts(labels)
        thermal = np.asarray(Image.open(dest / "images" / image["file_name"]))
        assert thermal.dtype == np.uint8 and thermal.shape == labels.shape
        assert thermal.max() > thermal.min()


def test_coco_panoptic_png_ids_give_the_class_pixel_counts(tiny_run, tmp_path):
    out, written = tiny_run
    dest = export_coco(out, tmp_path / "coco", images=False)
    assert not (dest / "images").exists()
    pan = json.loads((dest / "panoptic.json").read_text())
    images = {im["id"]: im for im in pan["images"]}
    cat_class = {c["id"]: c["autoseg_id"] for c in pan["categories"]}
    assert all(c["isthing"] == 0 for c in pan["categories"])
    for ann in pan["annotations"]:
        im = images[ann["image_id"]]
        labels = written[f"{im['autoseg_trajectory']}/{im['autoseg_stem']}"]
        ids = panoptic_ids(np.asarray(Image.open(dest / "panoptic" / ann["file_name"])))
        assert ids.shape == (im["height"], im["width"])
        rebuilt = np.full(labels.shape, 255, dtype=np.uint8)
        for seg in ann["segments_info"]:
            m = ids == seg["id"]
            assert m.sum() == seg["area"]
            x, y, w, h = seg["bbox"]
            assert m[y : y + h, x : x + w].sum() == seg["area"]
            rebuilt[m] = cat_class[seg["category_id"]]
        assert np.array_equal(ids == 0, labels == 255)  # void is the unknown label
        assert class_pixel_counts(rebuilt) == class_pixel_counts(labels)
        assert class_pixel_counts(labels)[255] == (128 // 4) * (160 // 5)


def test_coco_export_is_atomic_and_refuses_an_existing_dest(tiny_run, tmp_path):
    out, _ = tiny_run
    dest = tmp_path / "coco"
    dest.mkdir()
    with pytest.raises(ExportError, match="already exists"):
        export("coco", out, dest)
    assert list(dest.iterdir()) == []
    export("coco", out, dest, overwrite=True, images=False)
    assert (dest / "panoptic.json").is_file()
    with pytest.raises(ExportError, match="has no option"):
        export("coco", out, tmp_path / "other", ratios="1,0,0")
    assert not (tmp_path / "other").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["coco"]  # no temporary folder left
