"""End to end: ``autoseg experiment resolution`` and ``elevation`` on the tiny generated campaign.

Measured on the tiny campaign (seed 5, 4 frames, no refiner): land cover 10 m 0.483, 10 m + CRF
0.516, 1 m 0.516; elevation: 1 m truth DEM 0.476, 1 m truth DSM 0.536, the campaign's 3 m DEM
0.521. The assertions keep a margin below those differences.
"""

from __future__ import annotations

import csv

import pytest
from typer.testing import CliRunner


def _run(kind, campaign, out, experiment, *extra):
    from autoseg_app.cli import app

    result = CliRunner().invoke(
        app,
        ["experiment", kind, str(campaign), "--out", str(out), "--refiner", "none",
         "--experiment", experiment, *extra],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    with (out / kind / "table.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    return {(r["value"], r["score"]): float(r["mean"]) for r in rows}, rows


def _children(experiment):
    from autoseg_tasks import tracking

    client = tracking.client()
    exp = client.get_experiment_by_name(experiment)
    runs = client.search_runs([exp.experiment_id])
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    return [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parents[0].info.run_id]


@pytest.mark.slow
def test_resolution_from_the_cli(prefect_harness, tiny_campaign, tmp_path):
    """1 m land cover beats its 10 m mode; the CRF on the imagery recovers most of the gap."""
    out = tmp_path / "exp"
    mean, rows = _run("resolution", tiny_campaign, out, "test-resolution", "--resolutions", "10,1")
    assert sorted({r["value"] for r in rows}) == ["10m", "10m+crf", "1m", "1m+crf"]
    assert all(int(r["frames"]) == 4 for r in rows)
    assert mean[("1m", "projected")] > mean[("10m", "projected")] + 0.015
    assert mean[("10m+crf", "projected")] > mean[("10m", "projected")] + 0.015
    md = (out / "resolution" / "table.md").read_text()
    assert "mode of the 1 m truth land cover to 10 m" in md and "refined by the CRF" in md
    assert (out / "resolution" / "plot.png").read_bytes()[:4] == b"\x89PNG"
    children = _children("test-resolution")
    assert len(children) == 4
    assert {r.data.params["value"] for r in children} == {"10m", "10m+crf", "1m", "1m+crf"}
    assert all("truth land cover" in r.data.params["source"] for r in children)


@pytest.mark.slow
def test_elevation_from_the_cli(prefect_harness, tiny_campaign, tmp_path):
    """The 1 m DSM (trees and roofs) beats the bare 1 m DEM; every variant is labelled."""
    out = tmp_path / "exp"
    mean, rows = _run("elevation", tiny_campaign, out, "test-elevation")
    values = list(dict.fromkeys(r["value"] for r in rows))
    assert values == ["dem", "dem-1m", "dsm-1m", "dem-10m", "dem-30m"]
    assert mean[("dsm-1m", "projected")] > mean[("dem-1m", "projected")] + 0.03
    assert all(0.3 < mean[(v, "projected")] < 0.7 for v in values)
    md = (out / "elevation" / "table.md").read_text()
    assert "`dem-30m`: the campaign's DEM averaged to 30 m" in md
    assert "`dsm-1m`: the 1 m truth DSM" in md
    children = _children("test-elevation")
    assert len(children) == 5
