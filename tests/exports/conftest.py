"""A finished run to export: the tiny synthetic campaign with label PNGs written by autoseg's writer.

The labels are a fixed pattern holding every cm6 class and a block of 255 (unknown), so each
export's read-back can be compared class by class; the writers and the layout are the real ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from label_studio_sdk.converter import brush

from autoseg import classes
from autoseg.campaign import load_campaign
from autoseg.layout import OutputLayout
from autoseg.outputs import write_json, write_label_png


def pattern(h: int, w: int, shift: int, ids: tuple[int, ...]) -> np.ndarray:
    """Vertical bands of every class id (shifted per frame) with a 255 block in a corner."""
    cols = (np.arange(w) * len(ids) // w + shift) % len(ids)
    labels = np.broadcast_to(np.asarray(ids, dtype=np.uint8)[cols], (h, w)).copy()
    labels[: h // 4, : w // 5] = classes.UNKNOWN
    return labels


def write_run(out, campaign_dir, *, class_set: str = "cm6") -> dict[str, np.ndarray]:
    """Write run.json and labels/<stem>.png of every frame; return ``{key: labels}``."""
    scheme = classes.scheme(class_set)
    camp = load_campaign(campaign_dir)
    layout = OutputLayout(out)
    written = {}
    for traj in camp.trajectories:
        for i, fr in enumerate(traj.frames):
            labels = pattern(camp.config.camera.height, camp.config.camera.width, i, scheme.ids)
            write_label_png(layout.labels(traj.id, fr.stem), labels, scheme)
            written[f"{traj.id}/{fr.stem}"] = labels
    write_json(
        layout.run_record,
        {"campaign": str(campaign_dir), "out": str(out), "settings": {"class_set": class_set}},
    )
    return written


@pytest.fixture(scope="session")
def tiny_run(tiny_campaign, tmp_path_factory):
    """``(out_dir, {"<trajectory>/<stem>": labels})`` of the tiny campaign."""
    out = tmp_path_factory.mktemp("tiny-run") / "out"
    return out, write_run(out, tiny_campaign)


def annotated(tasks: list[dict], changes: dict[str, tuple[slice, slice, str]]) -> list[dict]:
    """What Label Studio's JSON export gives after an annotator accepted the predictions and
    repainted a rectangle of some frames with another class (``changes``: key -> rectangle, class).
    """
    out = []
    for i, task in enumerate(tasks):
        result = [dict(r, origin="manual") for r in task["predictions"][0]["result"]]
        key = f"{task['data']['autoseg_trajectory']}/{task['data']['autoseg_stem']}"
        if key in changes:
            rows, cols, name = changes[key]
            h, w = result[0]["original_height"], result[0]["original_width"]
            stroke = np.zeros((h, w), np.uint8)
            stroke[rows, cols] = 255
            result.append(
                {
                    "id": "stroke",
                    "from_name": "label",
                    "to_name": "image",
                    "type": "brushlabels",
                    "original_width": w,
                    "original_height": h,
                    "value": {
                        "format": "rle",
                        "rle": brush.mask2rle(stroke),
                        "brushlabels": [name],
                    },
                }
            )
        out.append(
            {
                "id": i + 1,
                "data": task["data"],
                "annotations": [
                    {"id": 10 + i, "result": [], "was_cancelled": True, "updated_at": "2027"},
                    {"id": 20 + i, "result": result, "was_cancelled": False, "updated_at": "2026"},
                ],
            }
        )
    return out


@pytest.fixture
def as_annotated():
    """:func:`annotated`: Label Studio's JSON export after an annotator's corrections."""
    return annotated
