"""The campaign flow's ``calibrate`` option: the estimation runs before any frame is labelled."""

from __future__ import annotations

import json
import shutil

import pytest


@pytest.mark.slow
def test_calibrate_records_the_estimate_then_labels(prefect_harness, tiny_campaign, tmp_path):
    """The tiny campaign is well calibrated (and too small to change): recorded, left alone."""
    from autoseg_flows.campaign import campaign_flow

    camp = tmp_path / "campaign"
    shutil.copytree(tiny_campaign, camp)
    before = (camp / "campaign.yaml").read_bytes()
    out = tmp_path / "out"
    campaign_flow(str(camp), str(out), refiner="none", track=False, calibrate=True)
    record = json.loads((out / "calibration.json").read_text())
    assert record["campaign"]["change"] is False
    assert len(record["campaign"]["frames"]) == 4
    assert (camp / "campaign.yaml").read_bytes() == before
    assert (out / "metrics.json").exists()  # the frames were labelled after it
