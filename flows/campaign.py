"""The campaign flow: validate, prepare the terrain, one subflow per trajectory, report.

Read top to bottom, it is the whole pipeline of the paper (Steps 1-3 plus evaluation):

1. validate the campaign (configuration, pose logs, frames) — bad input fails here, before work;
2. prepare the terrain: land cover and elevation onto the campaign's UTM grid (cached);
3. for each trajectory, a ``label-trajectory`` subflow labels frames in batches and writes the
   outputs, metrics and a nested MLflow run;
4. the campaign's metrics (dataset and trajectory-averaged mIoU), plots, legend, ``run.json``,
   the MLflow parent run and a Prefect markdown artifact.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

from prefect import flow, get_run_logger
from prefect.artifacts import create_markdown_artifact
from prefect.runtime import deployment
from prefect.runtime import flow_run as prefect_flow_run
from prefect.task_runners import TaskRunner, ThreadPoolTaskRunner
from pydantic import Field

from autoseg.campaign import Campaign, campaign_root, manifest_hash
from autoseg.config import CampaignConfig, with_source_overrides
from autoseg.layout import OutputLayout
from autoseg.outputs import (
    OutputFullError,
    files_bytes,
    is_out_of_space,
    remove_stale_temporaries,
    write_json,
)
from autoseg.pipeline import LabelSettings, frame_files
from autoseg.preflight import check_local_rasters, check_refiner
from autoseg.refine.registry import resolve_refiner
from autoseg.results import (
    CampaignMetrics,
    FrameCounts,
    RunRecord,
    RunSettings,
    TrajectorySummary,
)
from autoseg.safety import (
    OutputLock,
    SourcePolicy,
    check_output_location,
    check_untrusted_campaign,
    input_paths,
    redact,
)
from autoseg.settings import cache_dir
from autoseg.storage.campaigns import local_campaign
from autoseg.storage.lease import output_lease
from autoseg.storage.outputs import local_output, publish_outputs
from autoseg_flows.dead_runs import close_runs_killed_before_the_lock, record_process
from autoseg_flows.landcover import FIRST_PASS, correct_landcover, corrected_terrain
from autoseg_flows.parameters import ClassSet, Refiner
from autoseg_flows.trajectory import trajectory_flow

if TYPE_CHECKING:
    from prefect import Flow, State
    from prefect.client.schemas.objects import FlowRun
from autoseg_tasks import metric_keys, runtime, tracking
from autoseg_tasks.calibration import calibrate_task
from autoseg_tasks.report import report_task
from autoseg_tasks.reporting import metric_names, report_campaign_task
from autoseg_tasks.terrain import prepare_terrain_task


def _nan_if_none(value: float | None) -> float:
    return float("nan") if value is None else value


def markdown_table(
    result: CampaignMetrics, trajectories: list[TrajectorySummary], mlflow_link: str | None
) -> str:
    """Per-trajectory mIoU as a markdown table (the Prefect artifact)."""
    cs = result.class_set
    lines = [
        f"### mIoU per trajectory ({cs}, refiner {result.refiner})",
        "",
        "| trajectory | frames | failed | skipped | projected mIoU | refined mIoU |",
        "|---|---:|---:|---:|---:|---:|",
    ]

    def fmt(t: TrajectorySummary, kind: str) -> str:
        score = t.score(kind)
        v = None if score is None else score.miou
        return "-" if v is None else f"{v:.3f}"

    for t in trajectories:
        f = t.frames
        lines.append(
            f"| {t.trajectory} | {f.done} | {f.failed} | {f.skipped} | "
            f"{fmt(t, 'projected')} | {fmt(t, 'refined')} |"
        )
    for kind in ("projected", "refined"):
        if (r := result.score(kind)) is not None:
            lines.append(
                f"\n**{kind}**: dataset mIoU {_nan_if_none(r.dataset_miou):.3f}, "
                f"trajectory-averaged {_nan_if_none(r.trajectory_averaged_miou):.3f}"
            )
    if mlflow_link:
        lines.append(f"\nMLflow: {mlflow_link}")
    return "\n".join(lines)


def flow_run_name() -> str:
    """The campaign run's Prefect name: what differs between runs (campaign, refiner, class set)."""
    from prefect.runtime import flow_run

    p = flow_run.parameters
    name = Path(str(p.get("campaign", "campaign"))).name or "campaign"
    if name == "campaign.yaml":
        name = Path(str(p["campaign"])).parent.name
    return f"{name} | {p.get('refiner', 'auto')} | {p.get('class_set', 'cm6')}"


def _end_mlflow_runs(flow: Flow[..., Any], flow_run: FlowRun, state: State) -> None:
    """Flow hook: a failed or crashed campaign run leaves no MLflow run RUNNING."""
    tracking.end_open_runs(str(flow_run.id), "FAILED")


@flow(
    name="label-campaign",
    flow_run_name=flow_run_name,
    on_failure=[_end_mlflow_runs],
    on_crashed=[_end_mlflow_runs],
)
def campaign_flow(
    campaign: str,
    out: str,
    refiner: Refiner = "auto",
    class_set: ClassSet = "cm6",
    trajectories: list[str] | None = None,
    batch_size: Annotated[int, Field(ge=1)] = 8,
    workers: Annotated[int, Field(ge=1)] = 2,
    experiment: str | None = None,
    track: bool = True,
    refiner_options: dict[str, Any] | None = None,
    sources: dict[str, Any] | None = None,
    dask_address: str | None = None,
    ignore_below: Annotated[float | None, Field(ge=0.0, le=1.0)] = None,
    allow_partial_coverage: bool = False,
    correct_map: bool = False,
    two_pass: bool = False,
    calibrate: bool = False,
) -> dict[str, Any]:
    """Label a field campaign's thermal frames and evaluate them against ground truth.

    Args:
        campaign: path of the campaign folder (holds campaign.yaml and trajectories/).
        out: output folder (created; a rerun skips finished frames).
        refiner: how projected labels are refined (a registered refiner); ``auto``: SAM when a
            checkpoint is configured, else the best CPU refiner (the choice and its reason go to
            the log, ``run.json`` and the result).
        class_set: class set of the labels and metrics: cm6 | cm5 | cm3.
        trajectories: only these trajectory ids (default: all).
        batch_size: frames per task (thousands of one-frame tasks overload Prefect).
        workers: frame batches labelled concurrently (threads, each with its own GL context).
        experiment: MLflow experiment name (default: the campaign's name).
        track: log to MLflow.
        refiner_options: keyword options of the refiner (e.g. ``{"n_segments": 200}`` for slic,
            ``{"checkpoint": "/models/sam_vit_h_4b8939.pth"}`` for sam).
        sources: overrides of campaign.yaml's ``sources`` per layer, e.g. ``{"landcover":
            {"provider": "planetary-computer", "collection": "io-lulc-annual-v02"}}``.
        dask_address: run frame batches on this Dask cluster (``tcp://host:8786``) instead of
            local threads; workers must see the campaign, output and cache folders.
        ignore_below: write 255 (ignore) into the labels where the confidence map is below this
            probability; metrics stay those of the full labels (``confidence/<stem>.png`` and
            the coverage curve say what ignoring costs).
        allow_partial_coverage: run although land cover or elevation covers less than
            ``quality.min_coverage`` of a trajectory's footprint; the warning goes to the log and
            ``run.json`` (``coverage_warnings``).
        correct_map: write ``OUT/landcover_corrected.tif``, the land cover corrected by the
            flight's refined labels (:mod:`autoseg.landcover_update`, docs/results.md).
        two_pass: label every frame once into ``OUT/first_pass/``, correct the land cover from
            those labels, and label every frame again from the corrected map into ``OUT`` (the
            outputs are the second pass's; ``OUT/first_pass/metrics.json`` and
            ``OUT/landcover_corrected.json`` keep the first pass's figures). Implies
            ``correct_map``.
        calibrate: estimate the clock offset and the mount rotation first
            (:mod:`autoseg.calibration`, docs/calibration.md): ``OUT/calibration.json``, and a
            significant estimate written into ``campaign.yaml`` before any frame is labelled.
    """
    logger = get_run_logger()
    # a store's OUT gets a local staging folder, published frame by frame and its manifest last;
    # a store's campaign is staged (small files; frames stay there): autoseg.storage
    # a store prefix holds its own lock object (one writer across machines), taken before
    # staging touches the prefix and removed at the end, also on failure: docs/operations.md
    with output_lease(
        out, purpose=f"label-campaign {campaign}", flow_run_id=str(prefect_flow_run.id or "")
    ):
        out_dir = local_output(out, cache_dir())  # resolved: the same OUT from any working folder
        record_process(prefect_flow_run.id, logger, out_dir)  # a rerun closes it if killed now
        campaign_dir = str(campaign_root(local_campaign(campaign, cache_dir())))
        camp = runtime.campaign(campaign_dir, trajectories)
        config = with_source_overrides(camp.config, sources)  # validated before any work
        check_output_location(out_dir, input_paths(camp.root, config))  # never into an input
        if deployment.id is not None:  # inbox / REST / UI runs: the campaign is untrusted
            check_untrusted_campaign(camp.root, config, SourcePolicy.from_env())
        # one run per OUT folder on this machine
        with OutputLock(out_dir, purpose=f"label-campaign {campaign_dir}") as lock:
            lock.annotate(prefect_flow_run_id=str(prefect_flow_run.id or ""))  # before any work
            for stale in remove_stale_temporaries(out_dir):  # a killed run's; no writer is left
                logger.info("removed stale temporary %s", stale)
            _close_dead_run(lock.previous, logger)
            close_runs_killed_before_the_lock(
                out_dir, "label-campaign", str(prefect_flow_run.id or ""), logger
            )
            try:
                result = _label_campaign(
                    lock=lock,
                    logger=logger,
                    campaign_dir=campaign_dir,
                    out_dir=out_dir,
                    camp=camp,
                    config=config,
                    refiner=refiner,
                    class_set=class_set,
                    batch_size=batch_size,
                    workers=workers,
                    experiment=experiment,
                    track=track,
                    refiner_options=refiner_options,
                    sources=sources,
                    dask_address=dask_address,
                    ignore_below=ignore_below,
                    allow_partial_coverage=allow_partial_coverage,
                    correct_map=correct_map or two_pass,
                    two_pass=two_pass,
                    calibrate=calibrate,
                )
            except OSError as exc:  # full after the frames (plots, records, report): one error too
                if not is_out_of_space(exc):
                    raise
                raise _output_full(exc, camp, out_dir) from exc
            publish_outputs(out_dir)  # no-op for a local OUT; the store's manifest goes last
            return result


def _close_dead_run(previous: dict[str, Any] | None, logger: Any) -> None:
    """Mark the records of a run killed while holding OUT (kill -9) failed / crashed."""
    if not previous:
        return
    run_id = previous.get("mlflow_run_id")
    if run_id:
        try:
            client = tracking.client()
            dead = client.get_run(run_id)
            children = client.search_runs(
                [dead.info.experiment_id],
                filter_string=f"tags.mlflow.parentRunId = '{run_id}' and "
                "attributes.status = 'RUNNING'",
            )
            for run in [*children, dead]:
                if run.info.status == "RUNNING":
                    tracking.end_run(run.info.run_id, "FAILED")
            logger.warning("marked MLflow run %s of dead pid %s failed", run_id, previous["pid"])
        except Exception as exc:  # another tracking server, a deleted run: say so, go on
            logger.warning("could not close MLflow run %s of a dead run: %s", run_id, exc)
    flow_run_id = previous.get("prefect_flow_run_id")
    if flow_run_id:
        try:
            from prefect.client.orchestration import get_client
            from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterParentFlowRunId
            from prefect.states import Crashed

            with get_client(sync_client=True) as prefect:
                subflows = prefect.read_flow_runs(  # its trajectory runs were killed with it
                    flow_run_filter=FlowRunFilter(
                        parent_flow_run_id=FlowRunFilterParentFlowRunId(any_=[flow_run_id])
                    )
                )
                why = f"killed (pid {previous['pid']}) while writing its output"
                for stale in [prefect.read_flow_run(flow_run_id), *subflows]:
                    if stale.state is not None and not stale.state.is_final():
                        prefect.set_flow_run_state(stale.id, Crashed(message=why), force=True)
                        logger.warning(
                            "marked Prefect flow run %s (%s) crashed", stale.id, stale.name
                        )
        except Exception as exc:  # another Prefect API: say so, go on
            logger.warning("could not close Prefect flow run %s: %s", flow_run_id, exc)


def _output_full(exc: OutputFullError | OSError, camp: Campaign, out_dir: Path) -> OutputFullError:
    """The campaign-wide :class:`OutputFullError`; ``metrics.json`` lists the finished frames.

    The frames' own records (``<trajectory>/records/<stem>.json``) are already on disk; this adds
    ``OUT/metrics.json`` with the finished frames and the error (small: it usually fits once
    the partial frame is removed; if not, the error says so).
    """
    layout = OutputLayout(out_dir)
    finished = {
        t.id: [f.stem for f in t.frames if layout.record(t.id, f.stem).exists()]
        for t in camp.trajectories
    }
    done = sum(len(v) for v in finished.values())
    written = sum(
        files_bytes(frame_files(layout, tid, stem))
        for tid, stems in finished.items()
        for stem in stems
    )
    per_frame = written / done if done else getattr(exc, "bytes_per_frame", 0.0)
    full = OutputFullError(out_dir, per_frame, camp.frame_count - done, done)
    try:
        stopped = CampaignMetrics(
            stopped=str(full), frames=FrameCounts(done=done), finished=finished
        )
        write_json(layout.metrics, stopped.to_json())
    except OSError as write_error:  # not even that fits: the frame records are what is left
        full.args = (f"{full}; {layout.metrics} could not be written either ({write_error})",)
    return full


def _label_campaign(  # noqa: C901 (the flow's body, read top to bottom)
    *,
    lock: OutputLock,
    logger: Any,
    campaign_dir: str,
    out_dir: Path,
    camp: Campaign,
    config: CampaignConfig,
    refiner: str,
    class_set: str,
    batch_size: int,
    workers: int,
    experiment: str | None,
    track: bool,
    refiner_options: dict[str, Any] | None,
    sources: dict[str, Any] | None,
    dask_address: str | None,
    ignore_below: float | None,
    allow_partial_coverage: bool = False,
    correct_map: bool = False,
    two_pass: bool = False,
    calibrate: bool = False,
) -> dict[str, Any]:
    """The body of :func:`campaign_flow`, run while it holds the output folder's lock."""
    ids = [t.id for t in camp.trajectories]
    logger.info(
        "campaign %s: %d trajectories, %d frames", camp.config.name, len(ids), camp.frame_count
    )

    options = dict(refiner_options or {})
    choice = resolve_refiner(refiner, options)
    logger.info("refiner %s: %s", choice.name, choice.reason)
    refiner = choice.name
    if refiner == "sam":  # SAM's masks are cached apart from the vote (see docs/sam.md)
        options.setdefault("cache_dir", str(runtime.cache_dir() / "sam-masks"))
    runtime.Progress.stage("checking rasters")
    coverage_warnings: list[str] = []
    if not sources:  # overridden layers are checked by their providers
        check_local_rasters(  # a missing raster fails here, once, not after retries
            camp, allow_partial_coverage=allow_partial_coverage, warnings=coverage_warnings
        )
    for warning in coverage_warnings:
        logger.warning("%s (--allow-partial-coverage)", warning)
    runtime.Progress.stage(f"loading the refiner ({refiner})")
    check_refiner(refiner, options)  # a refiner that cannot start fails once, before any frame
    runtime.Progress.stage("preparing terrain")
    terrain_dir = prepare_terrain_task(campaign_dir, sources)
    if calibrate:  # campaign.yaml updated when significant: the fingerprint below hashes it
        runtime.Progress.stage("calibrating clock offset and mount")
        if calibrate_task(campaign_dir, terrain_dir, str(out_dir)).get("change"):
            # campaign.yaml changed: what run.json and MLflow record is the calibrated config
            camp = runtime.campaign(campaign_dir, [t.id for t in camp.trajectories])
            config = with_source_overrides(camp.config, sources)
    settings = LabelSettings(
        refiner=refiner, class_set=class_set, refiner_options=options, ignore_below=ignore_below
    )
    fingerprint = settings.fingerprint(extra=manifest_hash(campaign_dir) + terrain_dir)
    settings_record = RunSettings(  # run.json's settings
        refiner=refiner, class_set=class_set, refiner_options=options, ignore_below=ignore_below
    )

    experiment = experiment or camp.config.name
    parent = None
    if track:
        params = tracking.flatten(config.model_dump(mode="json", exclude={"synth"}))
        params.update(
            {
                "run.refiner": refiner,
                "run.refiner_requested": choice.requested,
                "run.refiner_reason": choice.reason,
                "run.class_set": class_set,
                "run.campaign": campaign_dir,
                "run.out": str(out_dir),
                "run.terrain": terrain_dir,
            }
        )
        parent = tracking.start_run(
            experiment,
            f"{refiner} {class_set} | {camp.config.name}",  # what differs first
            params=redact(params),  # no URL userinfo or query (SAS tokens) in MLflow
            tags=tracking.review_tags(
                "campaign",
                campaign=camp.config.name,
                refiner=refiner,
                class_set=class_set,
                out=str(out_dir),
            ),
        )
        lock.annotate(mlflow_run_id=parent)  # a rerun after kill -9 marks it failed

    runner: TaskRunner[Any]
    if dask_address:
        from prefect_dask.task_runners import DaskTaskRunner

        runner = DaskTaskRunner(address=dask_address)
    else:
        runner = ThreadPoolTaskRunner(max_workers=max(1, workers))

    def label_pass(dest: Path, tdir: str, fp: str, tracked: bool) -> list[TrajectorySummary]:
        done = []
        for tid in ids:
            runtime.Progress.stage(f"labelling {tid}")
            done.append(
                trajectory_flow.with_options(task_runner=runner)(
                    campaign_dir,
                    tid,
                    str(dest),
                    tdir,
                    settings,
                    fp,
                    batch_size=batch_size,
                    experiment=experiment if track and tracked else None,
                    parent_run_id=parent,
                    progress_per_batch=bool(dask_address),
                )
            )
        return done

    summaries: list[TrajectorySummary] = []
    status = "FAILED"
    try:
        labels_dir = out_dir / FIRST_PASS if two_pass else out_dir
        summaries = label_pass(labels_dir, terrain_dir, fingerprint, not two_pass)
        result = report_campaign_task(str(labels_dir), class_set, refiner, summaries)
        if correct_map:  # OUT/landcover_corrected.tif from the (first pass's) labels
            runtime.Progress.stage("correcting the land cover")
            first = {k: s.model_dump(mode="json") for k in ("projected", "refined")
                     if (s := result.score(k)) is not None}  # fmt: skip
            corrected = correct_landcover(
                campaign_dir, ids, labels_dir, out_dir, terrain_dir, settings, fingerprint,
                batch_size, extra={"first_pass": first} if two_pass else None,
            )  # fmt: skip
            logger.info(
                "land cover corrected by %d frames: %d cells seen, %d changed",
                corrected["frames"], corrected["cells_seen"], corrected["cells_changed"],
            )  # fmt: skip
        if two_pass:  # every frame again, from the corrected map
            write_json(OutputLayout(labels_dir).metrics, redact(result.to_json()))
            terrain2 = corrected_terrain(terrain_dir, out_dir, labels_dir / "corrected_terrain")
            fingerprint2 = settings.fingerprint(extra=manifest_hash(campaign_dir) + terrain2)
            summaries = label_pass(out_dir, terrain2, fingerprint2, True)
            result = report_campaign_task(str(out_dir), class_set, refiner, summaries)
        status = "FINISHED"
    except OutputFullError as exc:  # the campaign's figures, the records that still fit
        raise _output_full(exc, camp, out_dir) from exc
    finally:
        if parent and status == "FAILED":
            tracking.end_run(parent, status)
    layout = OutputLayout(out_dir)
    result.refiner_choice = choice
    link = None
    if parent:
        link = tracking.run_url(parent)
        result.mlflow_run_id = parent
        result.mlflow = link
    run_record = RunRecord(
        campaign=campaign_dir,
        out=str(out_dir),
        settings=settings_record,
        refiner_choice=choice,
        terrain=terrain_dir,
        fingerprint=fingerprint,
        mlflow_run_id=parent,
        mlflow_tracking_uri=tracking.tracking_uri() if track else None,
        config=json.loads(config.model_dump_json()),
        vertical_datum=camp.vertical_datum(),  # the geoid grid (or constant N) used
        terrain_info=json.loads((Path(terrain_dir) / "terrain.json").read_text()),
        coverage_warnings=coverage_warnings,  # --allow-partial-coverage let these through
    )
    # the schema of autoseg.results; URLs lose userinfo and query strings
    write_json(layout.run_record, redact(run_record.to_json()))
    write_json(layout.metrics, redact(result.to_json()))  # the schema of autoseg.results
    if parent:
        metrics = metric_keys.frame_metrics(result.frames)
        for kind in ("projected", "refined"):
            if (score := result.score(kind)) is not None:
                metrics.update(metric_names(score, kind, class_set))
        if result.confidence is not None:
            metrics.update(metric_keys.confidence_metrics(result.confidence, class_set))
        tracking.log_metrics(parent, metrics)
        files = [
            layout.metrics,
            layout.run_record,
            layout.legend,
            layout.confusion_plot("projected"),
            layout.confusion_plot("refined"),
            layout.coverage_plot,
            layout.reliability_plot,
        ]
        tracking.log_artifacts(parent, files)
        for t in ids:  # one folder per trajectory, so the strips do not overwrite each other
            tracking.log_artifacts(
                parent, [layout.samples(t), layout.per_frame_plot(t)], artifact_path=t
            )
        tracking.end_run(parent, "FINISHED")
    create_markdown_artifact(
        markdown=markdown_table(result, summaries, link),
        key="autoseg-miou",
        description=f"autoseg mIoU for {camp.config.name}",
    )
    runtime.Progress.stage("writing the report")
    result.report = report_task(str(out_dir), parent)  # OUT/report.html, MLflow, Prefect link
    return result.to_json()  # metrics.json's document (autoseg.results) and the report's path
