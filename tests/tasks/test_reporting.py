"""report_trajectory_task and report_campaign_task (tasks/reporting.py), as plain functions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from autoseg.layout import OutputLayout
from autoseg.metrics import mean_iou
from autoseg.result_files import read_trajectory_metrics
from autoseg.results import CampaignMetrics, FrameNote, TrajectorySummary


@pytest.fixture(scope="module")
def reported(tiny_campaign, tiny_labelled):
    from prefect.logging import disable_run_logger

    from autoseg_tasks.reporting import report_campaign_task, report_trajectory_task

    out, settings, _, outcomes = tiny_labelled
    tid = outcomes[0].trajectory
    skipped = [FrameNote(frame="f-missing", reason="no such file")]
    with disable_run_logger():
        summary = report_trajectory_task.fn(
            str(tiny_campaign), tid, str(out), settings.class_set, outcomes, skipped
        )
        campaign = report_campaign_task.fn(str(out), settings.class_set, "none", [summary])
    return out, outcomes, summary, campaign


def test_trajectory_report_writes_the_summary_of_its_outcomes(reported):
    out, outcomes, summary, _ = reported
    assert isinstance(summary, TrajectorySummary)
    assert summary.frames.done == 4 and summary.frames.skipped == 1
    assert summary.frames.with_ground_truth == 4
    assert [f.frame for f in summary.failures] == ["f-missing"]
    total = np.sum([o.matrices()[1] for o in outcomes], axis=0)
    assert summary.refined.miou == pytest.approx(mean_iou(total))
    layout = OutputLayout(out)
    assert read_trajectory_metrics(layout.trajectory_metrics(summary.trajectory)) == summary
    assert layout.samples(summary.trajectory).read_bytes()[:4] == b"\x89PNG"
    assert layout.per_frame_plot(summary.trajectory).read_bytes()[:4] == b"\x89PNG"
    classes_json = layout.labels(summary.trajectory, "x").parent / "classes.json"
    assert json.loads(classes_json.read_text())["scheme"] == "cm6"


def test_campaign_report_sums_the_trajectories_and_draws_the_plots(reported):
    out, _, summary, campaign = reported
    assert isinstance(campaign, CampaignMetrics)
    assert campaign.frames == summary.frames
    assert campaign.refined.dataset_miou == pytest.approx(summary.refined.miou)
    assert campaign.trajectories[summary.trajectory].refined == summary.refined
    layout = OutputLayout(out)
    for path in (layout.legend, layout.confusion_plot("refined"), layout.coverage_plot):
        assert path.read_bytes()[:4] == b"\x89PNG", path
