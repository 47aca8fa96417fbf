"""The result models: the metrics.json and run.json schemas, their versions, old files, summaries
of real outcomes."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from autoseg import classes
from autoseg.metrics import confusion_matrix, mean_iou
from autoseg.outputs import write_json
from autoseg.refine.registry import RefinerChoice
from autoseg.result_files import (
    MetricsError,
    json_schemas,
    parse_trajectory_metrics,
    read_metrics,
    read_run_record,
    read_trajectory_metrics,
    schema_path,
)
from autoseg.results import (
    RUN_SCHEMA_VERSION,
    SCHEMA_VERSION,
    CampaignMetrics,
    FrameNote,
    FrameOutcome,
    RunRecord,
    RunSettings,
)
from autoseg.summaries import campaign_metrics, trajectory_summary

LEGACY = Path(__file__).parent / "data" / "metrics"
LEGACY_RUN = Path(__file__).parent / "data" / "run" / "v0" / "run.json"  # as the flow wrote it


def _outcomes(tid: str, seed: int, frames: int = 3) -> list[FrameOutcome]:
    c = classes.scheme("cm6").num_classes
    rng = np.random.default_rng(seed)
    out = []
    for i in range(frames):
        truth = rng.integers(0, c, (24, 30)).astype(np.uint8)
        pred = np.where(rng.random(truth.shape) < 0.7, truth, 0).astype(np.uint8)
        cm = confusion_matrix(pred, truth, c).tolist()
        out.append(FrameOutcome(tid, f"f{i}", "done", None, cm, cm, unknown_fraction=0.1 * i))
    return out


def test_shipped_schemas_are_the_models():
    """The files in autoseg/data are regenerated (python -m autoseg.result_files) when a model moves."""
    for key, schema in json_schemas().items():
        shipped = json.loads(schema_path(key).read_text())
        assert shipped == json.loads(json.dumps(schema)), (
            f"{schema_path(key)} is stale: run python -m autoseg.result_files"
        )
        assert f"/v{SCHEMA_VERSION}/" in shipped["$id"]


def test_a_summary_of_real_outcomes_matches_the_schema_and_its_numbers():
    outcomes = _outcomes("t1", 1) + [FrameOutcome("t1", "bad", "failed", "render failed")]
    skipped = [FrameNote(frame="gone", reason="no file")]
    summary = trajectory_summary("t1", "cm6", outcomes, skipped, max_unknown_fraction=0.15)
    assert summary.frames.model_dump() == {
        "done": 3,
        "reused": 0,
        "failed": 1,
        "skipped": 1,
        "with_ground_truth": 3,
        "degraded": 1,  # unknown 0.2 > 0.15
    }
    assert [d.frame for d in summary.degraded] == ["f2"]
    assert [f.frame for f in summary.failures] == ["bad", "gone"]
    total = np.sum([o.matrices()[1] for o in outcomes[:3]], axis=0)
    assert summary.refined.miou == pytest.approx(mean_iou(total))
    assert summary.per_frame_miou.refined == pytest.approx(
        [mean_iou(o.matrices()[1]) for o in outcomes[:3]]
    )
    doc = summary.to_json()
    assert doc["schema_version"] == SCHEMA_VERSION
    assert "confidence" not in doc and "restored_classes" not in doc  # not measured: absent
    jsonschema.validate(doc, json.loads(schema_path("trajectory").read_text()))
    assert parse_trajectory_metrics(json.dumps(doc)) == summary

    other = trajectory_summary("t2", "cm6", _outcomes("t2", 2), max_unknown_fraction=0.15)
    campaign = campaign_metrics("cm6", "none", [summary, other])
    assert campaign.frames.done == 6 and campaign.frames.failed == 1
    assert campaign.refined.trajectory_averaged_miou == pytest.approx(
        (summary.refined.miou + other.refined.miou) / 2
    )
    assert set(campaign.trajectories) == {"t1", "t2"}
    jsonschema.validate(campaign.to_json(), json.loads(schema_path("campaign").read_text()))


@pytest.mark.parametrize("name", ["v0-crf", "v0-confidence"])
def test_files_written_before_versions_read_as_version_0(name):
    path = LEGACY / name / "metrics.json"
    raw = json.loads(path.read_text())
    metrics = read_metrics(path)
    assert metrics.schema_version == 0
    assert metrics.refined.dataset_miou == raw["refined"]["dataset_miou"]
    assert metrics.frames.done == raw["frames"]["done"] and metrics.frames.degraded == 0
    assert metrics.refiner_choice.name == raw["refiner"]
    traj = read_trajectory_metrics(LEGACY / name / "t01_along_river" / "metrics.json")
    assert traj.schema_version == 0 and traj.max_unknown_fraction is None
    # the current schema accepts them as they are
    jsonschema.validate(raw, json.loads(schema_path("campaign").read_text()))


def test_a_newer_file_asks_for_an_upgrade(tmp_path):
    path = tmp_path / "metrics.json"
    doc = read_metrics(LEGACY / "v0-crf" / "metrics.json").to_json()
    path.write_text(json.dumps({**doc, "schema_version": SCHEMA_VERSION + 1}))
    with pytest.raises(MetricsError, match=f"schema_version {SCHEMA_VERSION + 1}.*upgrade autoseg"):
        read_metrics(path)


def test_a_file_that_is_not_metrics_names_the_model(tmp_path):
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps({"frames": {"done": "many"}, "class_set": "cm6", "refiner": "x"}))
    with pytest.raises(MetricsError, match="does not match the CampaignMetrics schema"):
        read_metrics(path)
    path.write_text(json.dumps({"frames": {"done": 1}}))  # neither a run nor a stopped run
    with pytest.raises(MetricsError, match="need class_set and refiner"):
        read_metrics(path)


def test_a_stopped_run_is_a_valid_campaign_file(tmp_path):
    stopped = CampaignMetrics(stopped="OUT is full", finished={"t1": ["f0"]})
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps(stopped.to_json()))
    assert read_metrics(path).finished == {"t1": ["f0"]}


def _run_record() -> RunRecord:
    return RunRecord(
        campaign="/data/site-x",
        out="/data/out",
        settings=RunSettings(
            refiner="sam", class_set="cm6", refiner_options={"points": 32}, ignore_below=0.4
        ),
        refiner_choice=RefinerChoice("auto", "sam", "a SAM checkpoint is configured"),
        terrain="/cache/terrain/ab12",
        fingerprint="f00d",
        mlflow_run_id="0123abcd",
        mlflow_tracking_uri="http://127.0.0.1:5000",
        config={"name": "site-x", "camera": {"fx": 600.0}},
        vertical_datum={"altitude": "ellipsoid", "geoid_height_m": 47.3},
        terrain_info={"crs": "EPSG:32632", "landcover_coverage": 0.97},
        coverage_warnings=["elevation raster covers 88 % of t01's footprint"],
    )


def test_a_run_record_round_trips_through_run_json(tmp_path):
    record = _run_record()
    path = tmp_path / "run.json"
    write_json(path, record.to_json())  # as the campaign flow writes it
    doc = json.loads(path.read_text())
    assert doc["schema_version"] == RUN_SCHEMA_VERSION == 1
    assert doc["settings"] == {
        "refiner": "sam",
        "class_set": "cm6",
        "refiner_options": {"points": 32},
        "ignore_below": 0.4,
    }
    assert doc["refiner_choice"] == {
        "requested": "auto",
        "name": "sam",
        "reason": "a SAM checkpoint is configured",
    }
    jsonschema.validate(doc, json.loads(schema_path("run").read_text()))
    back = read_run_record(path)
    assert back == record
    assert back.refiner_choice == RefinerChoice("auto", "sam", "a SAM checkpoint is configured")
    # a run without MLflow writes the keys as null, and reads them back as None
    write_json(path, RunRecord(campaign="/c").to_json())
    doc = json.loads(path.read_text())
    assert doc["mlflow_run_id"] is None and doc["coverage_warnings"] == []
    assert read_run_record(path).mlflow_run_id is None


def test_a_run_json_written_before_versions_reads_as_version_0():
    raw = json.loads(LEGACY_RUN.read_text())
    assert "schema_version" not in raw
    run = read_run_record(LEGACY_RUN)
    assert run.schema_version == 0
    assert run.settings.class_set == "cm6" and run.settings.refiner == "crf"
    assert run.refiner_choice == RefinerChoice("auto", "crf", "no SAM checkpoint configured")
    assert run.terrain == raw["terrain"] and run.fingerprint == raw["fingerprint"]
    assert run.config == raw["config"] and run.terrain_info == raw["terrain_info"]
    assert run.vertical_datum == raw["vertical_datum"] and run.mlflow_run_id is None
    # nothing is lost: the model writes the same document, plus the version it read
    assert run.to_json() == {**raw, "schema_version": 0}
    # the current schema accepts it as it is
    jsonschema.validate(raw, json.loads(schema_path("run").read_text()))


def test_a_partial_run_json_reads_with_defaults(tmp_path):
    path = tmp_path / "run.json"
    path.write_text(json.dumps({"settings": {"class_set": "cm3"}}))
    run = read_run_record(path)
    assert run.settings.class_set == "cm3" and run.settings.refiner is None
    assert run.campaign is None and run.terrain is None and run.coverage_warnings == []
    assert run.settings.model_dump(exclude_unset=True) == {"class_set": "cm3"}


def test_a_bad_or_newer_run_json_says_what_to_do(tmp_path):
    path = tmp_path / "run.json"
    path.write_text(json.dumps({**_run_record().to_json(), "schema_version": 2}))
    with pytest.raises(MetricsError, match="schema_version 2, this autoseg reads up to 1.*upgrade"):
        read_run_record(path)
    path.write_text(json.dumps({"campaign": "/c", "setings": {}}))
    with pytest.raises(MetricsError, match="does not match the RunRecord schema"):
        read_run_record(path)
    path.write_text("{")
    with pytest.raises(MetricsError, match="run.json is not valid JSON"):
        read_run_record(path)
