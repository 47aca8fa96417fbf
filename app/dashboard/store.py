"""Campaign and trajectory runs as the dashboard shows them, read with ``MlflowClient``.

Runs are found by the tags the flows set (``autoseg.level``, ``autoseg.campaign``,
``autoseg.refiner``, ``autoseg.class_set``, ``autoseg.trajectory``) and their metrics by the keys of
:mod:`autoseg_tasks.metric_keys`; per-frame mIoU comes from each trajectory run's ``metrics.json``.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from mlflow.entities import Run
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient

from autoseg.result_files import MetricsError, parse_trajectory_metrics
from autoseg_tasks import metric_keys as keys

LEVEL = "tags.`autoseg.level`"


@dataclass
class CampaignRun:
    """One campaign run (an MLflow run with ``autoseg.level = campaign``)."""

    run_id: str
    experiment_id: str
    name: str
    campaign: str
    started: datetime
    status: str
    refiner: str
    class_set: str
    frames: dict[str, int]
    miou: dict[str, float | None]  # "projected", "refined", "projected_trajavg", "refined_trajavg"
    prefect_flow_run_id: str | None = None
    out: str | None = None

    @property
    def date(self) -> str:
        """Start time, UTC, to the minute."""
        return self.started.strftime("%Y-%m-%d %H:%M UTC")


@dataclass
class TrajectoryRun:
    """One trajectory of a campaign run (its nested MLflow run)."""

    run_id: str
    trajectory: str
    frames: dict[str, int]
    miou: dict[str, float | None]  # "projected", "refined"
    iou: dict[str, dict[str, float]]  # kind -> class -> IoU
    per_frame: dict[str, list] = field(default_factory=dict)  # "frame", "projected", "refined"


def _tag(run: Run, key: str, default: str = "") -> str:
    return run.data.tags.get(f"autoseg.{key}", default)


def _campaign_run(run: Run) -> CampaignRun:
    m, cs = run.data.metrics, _tag(run, "class_set", run.data.params.get("run.class_set", ""))
    return CampaignRun(
        run_id=run.info.run_id,
        experiment_id=run.info.experiment_id,
        name=run.info.run_name or run.info.run_id,
        campaign=_tag(run, "campaign", run.data.params.get("name", "")),
        started=datetime.fromtimestamp(run.info.start_time / 1000, tz=UTC),
        status=run.info.status,
        refiner=_tag(run, "refiner", run.data.params.get("run.refiner", "")),
        class_set=cs,
        frames={k: int(m.get(keys.frames(k), 0)) for k in keys.FRAME_COUNTS},
        miou={
            **{k: m.get(keys.miou(k, cs)) for k in keys.KINDS},
            **{f"{k}_trajavg": m.get(keys.miou(k, cs, trajectory_avg=True)) for k in keys.KINDS},
        },
        prefect_flow_run_id=_tag(run, "prefect_flow_run_id") or None,
        out=_tag(run, "out") or None,
    )


class Store:
    """Read-only access to the campaign runs of an MLflow tracking store."""

    def __init__(self, tracking_uri: str) -> None:
        self.tracking_uri = tracking_uri
        self.client = MlflowClient(tracking_uri=tracking_uri)

    def _experiment_ids(self) -> list[str]:
        return [e.experiment_id for e in self.client.search_experiments()]

    def campaign_runs(
        self,
        campaign: str | None = None,
        refiner: str | None = None,
        class_set: str | None = None,
    ) -> list[CampaignRun]:
        """Campaign runs, newest first, optionally only those of a campaign / refiner / class set."""
        ids = self._experiment_ids()
        if not ids:
            return []
        runs = self.client.search_runs(
            ids,
            filter_string=f"{LEVEL} = 'campaign'",
            order_by=["attributes.start_time DESC"],
            max_results=1000,
        )
        out = [_campaign_run(r) for r in runs]
        return [
            r
            for r in out
            if (not campaign or r.campaign == campaign)
            and (not refiner or r.refiner == refiner)
            and (not class_set or r.class_set == class_set)
        ]

    def campaign_run(self, run_id: str) -> CampaignRun | None:
        """The campaign run ``run_id`` (None if there is none)."""
        try:
            run = self.client.get_run(run_id)
        except MlflowException:
            return None
        if run.data.tags.get("autoseg.level") != "campaign":
            return None
        return _campaign_run(run)

    def trajectories(self, parent: CampaignRun, *, per_frame: bool = True) -> list[TrajectoryRun]:
        """The trajectory runs of ``parent``, by trajectory id."""
        runs = self.client.search_runs(
            [parent.experiment_id],
            filter_string=f"tags.mlflow.parentRunId = '{parent.run_id}' and {LEVEL} = 'trajectory'",
            max_results=1000,
        )
        cs = parent.class_set
        out = []
        for run in runs:
            m = run.data.metrics
            iou = {
                kind: {
                    k.rsplit("/", 1)[1]: v
                    for k, v in m.items()
                    if k.startswith(keys.iou(kind, cs, ""))
                }
                for kind in keys.KINDS
            }
            out.append(
                TrajectoryRun(
                    run_id=run.info.run_id,
                    trajectory=_tag(run, "trajectory", run.info.run_name or ""),
                    frames={k: int(m.get(keys.frames(k), 0)) for k in keys.FRAME_COUNTS},
                    miou={k: m.get(keys.miou(k, cs)) for k in keys.KINDS},
                    iou=iou,
                    per_frame=self._per_frame(run.info.run_id) if per_frame else {},
                )
            )
        return sorted(out, key=lambda t: t.trajectory)

    def _per_frame(self, run_id: str) -> dict[str, list]:
        data = self.artifact(run_id, "metrics.json")
        if data is None:
            return {}
        try:
            summary = parse_trajectory_metrics(data, f"metrics.json of MLflow run {run_id}")
        except MetricsError:  # a damaged or foreign artifact: the page shows no sparkline
            return {}
        return {} if summary.per_frame_miou is None else summary.per_frame_miou.model_dump()

    def artifact(self, run_id: str, path: str) -> bytes | None:
        """The bytes of artifact ``path`` of run ``run_id`` (None if it does not exist)."""
        with tempfile.TemporaryDirectory(prefix="autoseg-dashboard-") as tmp:
            try:
                local = self.client.download_artifacts(run_id, path, tmp)
            except (MlflowException, OSError):
                return None
            p = Path(local)
            return p.read_bytes() if p.is_file() else None
