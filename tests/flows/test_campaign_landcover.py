"""The campaign flow's corrected land cover (``correct_map``) and ``two_pass`` (issue 16)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import rasterio


@pytest.mark.slow
def test_two_pass_writes_the_corrected_map_and_both_passes(
    prefect_harness, tiny_campaign, tmp_path
):
    """Unrefined labels are the map's own projection: the flight confirms it, the second pass
    reproduces the first, and the corrected map is a COG on the land cover's grid."""
    from autoseg_flows.campaign import campaign_flow

    out = tmp_path / "out"
    result = campaign_flow(str(tiny_campaign), str(out), refiner="none", track=False, two_pass=True)
    record = json.loads((out / "landcover_corrected.json").read_text())
    assert record["frames"] == 4 and record["cells_seen"] > 100
    assert record["cells_changed"] <= 0.01 * record["cells_seen"]
    first = json.loads((out / "first_pass" / "metrics.json").read_text())
    assert record["first_pass"]["projected"]["dataset_miou"] == first["projected"]["dataset_miou"]
    assert abs(result["projected"]["dataset_miou"] - first["projected"]["dataset_miou"]) < 0.01
    with rasterio.open(out / "landcover_corrected.tif") as ds:
        corrected = ds.read(1)
        assert ds.tags(ns="IMAGE_STRUCTURE").get("LAYOUT") == "COG"
        terrain = json.loads((out / "run.json").read_text())["terrain"]
        with rasterio.open(f"{terrain}/landcover.tif") as src:
            assert (ds.transform, ds.shape, ds.crs) == (src.transform, src.shape, src.crs)
            original = src.read(1)
    assert (corrected != original).mean() < 0.001
    stems = sorted(p.name for p in (out / "first_pass").glob("*/labels/*.png"))
    assert stems == sorted(p.name for p in out.glob("*/labels/*.png")) and len(stems) == 4
    # a rerun reuses both passes' frames and rewrites the same map
    again = campaign_flow(str(tiny_campaign), str(out), refiner="none", track=False, two_pass=True)
    assert again["frames"]["reused"] == 4
    with rasterio.open(out / "landcover_corrected.tif") as ds:
        np.testing.assert_array_equal(ds.read(1), corrected)
