"""End to end: ``autoseg experiment pose-error`` on the tiny generated campaign."""

from __future__ import annotations

import csv
import json

import pytest
from typer.testing import CliRunner


@pytest.mark.slow
def test_pose_error_from_the_cli(prefect_harness, tiny_campaign, tmp_path):
    """2 sigmas x 2 seeds: a 30 m horizontal error costs mIoU; tables, plot and runs exist."""
    from autoseg_app.cli import app
    from autoseg_tasks import tracking

    out = tmp_path / "exp"
    result = CliRunner().invoke(
        app,
        ["experiment", "pose-error", str(tiny_campaign), "--out", str(out),
         "--sigmas", "horizontal=0,2,30", "--seeds", "2", "--refiner", "none"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    dest = out / "pose-error"
    with (dest / "table.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    key = [(r["factor"], float(r["value"]), r["score"], int(r["n"])) for r in rows]
    assert key == [
        ("horizontal", 0.0, "projected", 1),
        ("horizontal", 0.0, "refined", 1),
        ("horizontal", 2.0, "projected", 2),
        ("horizontal", 2.0, "refined", 2),
        ("horizontal", 30.0, "projected", 2),
        ("horizontal", 30.0, "refined", 2),
    ]
    mean = {(float(r["value"]), r["score"]): float(r["mean"]) for r in rows}
    assert mean[(30.0, "projected")] < mean[(0.0, "projected")] - 0.02
    assert mean[(30.0, "refined")] < mean[(0.0, "refined")]
    assert all(int(r["frames"]) == 4 for r in rows)  # the tiny preset's 4 frames, none failed
    md = (dest / "table.md").read_text()
    assert md.count("| horizontal |") == 6 and "95 % band" in md
    assert (dest / "plot.png").read_bytes()[:4] == b"\x89PNG"
    records = json.loads((dest / "records.json").read_text())["records"]
    assert len(records) == 1 + 2 * 2
    # one parent MLflow run with one nested run per cell
    client = tracking.client()
    exp = client.get_experiment_by_name("autoseg-experiments")
    runs = client.search_runs([exp.experiment_id])
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parents[0].info.run_id]
    assert len(children) == 5
    assert {r.data.params["factor"] for r in children} == {"baseline", "horizontal"}
