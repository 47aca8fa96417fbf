"""The experiment flow: the paper's ablations (Sec. V) on any campaign with ground truth.

1. the campaign is read and its terrain prepared (the campaign flow's cache: a campaign already
   labelled, or an earlier experiment, reads nothing again);
2. the kind's grid (:mod:`autoseg.experiments.grid`) is run as a fan-out of ``experiment-cells``
   tasks (threads; each thread keeps one labeler and its GL context, the frames are read once per
   process); a factor that does not change the pose (the refiner) reuses one render per frame;
3. each cell becomes a nested MLflow run under the experiment's run (when ``track``);
4. ``OUT/<kind>/table.csv``, ``table.md``, ``plot.png`` and ``records.json`` are written
   (:mod:`autoseg.experiments.table`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

from prefect import flow, get_run_logger
from prefect.artifacts import create_markdown_artifact
from prefect.task_runners import ThreadPoolTaskRunner
from pydantic import Field

from autoseg.campaign import campaign_root
from autoseg.experiments.grid import (
    DEFAULT_OFFSETS,
    DEFAULT_SIGMAS,
    UNITS,
    Cell,
    pose_error_cells,
    refiner_cells,
    time_offset_cells,
    variant_cells,
)
from autoseg.experiments.table import (
    aggregate,
    plot_table,
    tolerance_sigma,
    write_csv,
    write_markdown,
)
from autoseg.experiments.variants import (
    DEFAULT_COARSE_DEM,
    DEFAULT_RESOLUTIONS,
    Variant,
    elevation_variants,
    resolution_variants,
)
from autoseg.outputs import write_json
from autoseg.refine.registry import resolve_refiner
from autoseg_flows.parameters import ClassSet, Refiner
from autoseg_tasks import runtime, tracking
from autoseg_tasks.experiment import evaluate_cells_task, variant_terrain_task
from autoseg_tasks.terrain import prepare_terrain_task

if TYPE_CHECKING:
    from prefect import Flow, State
    from prefect.client.schemas.objects import FlowRun

Kind = Literal["pose-error", "time-offset", "refiner", "resolution", "elevation"]
#: the refiners of the ``refiner`` kind (``sam`` is added when a checkpoint is configured)
CPU_REFINERS = ("none", "slic", "felzenszwalb", "crf")


def _groups(kind: str, cells: list[Cell]) -> list[list[Cell]]:
    """Cells evaluated together: the refiners of one class set share a render."""
    if kind != "refiner":
        return [[c] for c in cells]
    by: dict[str, list[Cell]] = {}
    for c in cells:
        by.setdefault(c.class_set, []).append(c)
    return list(by.values())


def _end_mlflow_runs(flow: Flow[..., Any], flow_run: FlowRun, state: State) -> None:
    tracking.end_open_runs(str(flow_run.id), "FAILED")


@flow(name="experiment", on_failure=[_end_mlflow_runs], on_crashed=[_end_mlflow_runs])
def experiment_flow(  # noqa: C901 (the flow's body, read top to bottom)
    kind: Kind,
    campaign: str,
    out: str,
    sigmas: dict[str, list[float]] | None = None,
    seeds: Annotated[int, Field(ge=1)] = 3,
    offsets: list[float] | None = None,
    refiners: list[str] | None = None,
    frames_every: Annotated[int, Field(ge=1)] = 1,
    refiner: Refiner = "auto",
    class_set: ClassSet = "cm6",
    class_sets: list[str] | None = None,
    refiner_options: dict[str, Any] | None = None,
    tolerance: Annotated[float, Field(ge=0.0)] = 0.05,
    resolutions: list[float] | None = None,
    landcover_crf: bool = True,
    coarse_dem: list[float] | None = None,
    workers: Annotated[int, Field(ge=1)] = 2,
    experiment: str | None = None,
    track: bool = True,
) -> dict[str, Any]:
    """Run one experiment kind on a campaign and write its table and plot under ``out/<kind>``.

    Args:
        kind: ``pose-error`` (Gaussian noise on horizontal position, altitude, attitude),
            ``time-offset`` (clock offsets added to the frame times), ``refiner`` (every
            refiner x class set on the unperturbed poses), ``resolution`` (land cover
            resolution, with / without the land cover CRF) or ``elevation`` (DEM / DSM /
            coarser DEM); the last two rebuild the terrain per cell.
        campaign: the campaign folder (with ground truth).
        out: output folder; the kind's files go to ``out/<kind>/``.
        sigmas: pose-error grid per factor, e.g. ``{"horizontal": [0, 2, 8]}`` (default: 0, 1,
            2, 4, 8 m for position and altitude; 0, 0.5, 1, 2, 3.5, 5 deg for attitude).
        seeds: noise seeds per non-zero sigma (the 95 % band is over these).
        offsets: time-offset grid in seconds (default -1 ... 1).
        refiners: refiner kind's refiners (default none, slic, felzenszwalb, crf, and sam when a
            checkpoint is configured).
        frames_every: score every k-th frame with ground truth of each trajectory.
        refiner: the refiner of the pose-error and time-offset cells (``auto`` as in the
            campaign flow).
        class_set: class set of the pose-error and time-offset cells.
        class_sets: class sets of the refiner kind (default cm6, cm5, cm3).
        refiner_options: options of the refiners (e.g. ``{"checkpoint": ...}`` for sam).
        tolerance: pose-error: report the sigma at which the 95 % band lies this far (mIoU)
            below the unperturbed value.
        resolutions: resolution kind: land cover resolutions in metres (default 10, 5, 2, 1),
            each the mode of the finest land cover the campaign has.
        landcover_crf: resolution kind: also run each resolution refined by the land cover CRF
            on the campaign's imagery (skipped, with the reason in the table, without imagery).
        coarse_dem: elevation kind: resolutions the campaign's DEM is averaged to (default 10,
            30 m), beside the DEM itself and a generated campaign's 1 m truth DEM and DSM.
        workers: cells evaluated concurrently (threads, each with its own GL context).
        experiment: MLflow experiment name (default ``autoseg-experiments``).
        track: log a run per experiment with a nested run per cell.
    """
    logger = get_run_logger()
    campaign_dir = str(campaign_root(campaign))
    camp = runtime.campaign(campaign_dir)
    if camp.config.labels is None:
        raise ValueError(f"{campaign_dir}: experiments need ground truth (campaign.yaml labels:)")
    options = dict(refiner_options or {})
    if kind == "pose-error":
        grid = sigmas if sigmas is not None else {k: list(v) for k, v in DEFAULT_SIGMAS.items()}
        cells = pose_error_cells(grid, seeds, class_set)
    elif kind == "time-offset":
        offsets = list(offsets if offsets is not None else DEFAULT_OFFSETS)
        if 0.0 not in offsets:
            offsets.append(0.0)
        cells = time_offset_cells(sorted(offsets), class_set)
    elif kind == "refiner":
        if refiners is None:
            sam = resolve_refiner("auto", options).name == "sam"
            refiners = [*CPU_REFINERS, *(["sam"] if sam else [])]
        cells = refiner_cells(refiners, class_sets or ["cm6", "cm5", "cm3"])
    elif kind in ("resolution", "elevation"):
        cells = []  # one per terrain variant, once the campaign's terrain is known
    else:
        raise ValueError(f"unknown experiment kind {kind!r}")
    chosen = resolve_refiner(refiner, options).name if kind != "refiner" else "none"
    if chosen == "sam":
        options.setdefault("cache_dir", str(runtime.cache_dir() / "sam-masks"))
    terrain_dir = prepare_terrain_task(campaign_dir)
    variants: dict[str, Variant] = {}
    skipped: list[str] = []
    if kind in ("resolution", "elevation"):
        _, meta = runtime.terrain(terrain_dir)
        found, skipped = (
            resolution_variants(camp, meta, terrain_dir,
                                resolutions or DEFAULT_RESOLUTIONS, landcover_crf)
            if kind == "resolution"
            else elevation_variants(camp, meta, terrain_dir, coarse_dem or DEFAULT_COARSE_DEM)
        )  # fmt: skip
        variants = {v.name: v for v in found}
        cells = variant_cells(kind, list(variants), class_set)
        for reason in skipped:
            logger.info("%s: %s", kind, reason)
    logger.info(
        "%s: %d cells, refiner %s, every %d-th frame", kind, len(cells), chosen, frames_every
    )
    dest = Path(out).resolve() / kind
    dest.mkdir(parents=True, exist_ok=True)

    experiment = experiment or "autoseg-experiments"
    parent = None
    if track:
        parent = tracking.start_run(
            experiment,
            f"{kind} | {camp.config.name}",
            params={
                "experiment.kind": kind,
                "experiment.campaign": campaign_dir,
                "experiment.frames_every": str(frames_every),
                "experiment.refiner": chosen,
                "experiment.class_set": class_set,
                "experiment.seeds": str(seeds),
                "experiment.terrain": terrain_dir,
                "experiment.cells": str(len(cells)),
            },
            tags=tracking.review_tags("experiment", campaign=camp.config.name, kind=kind),
        )
    records: list[dict[str, Any]] = []
    status = "FAILED"
    try:
        runner: ThreadPoolTaskRunner[Any] = ThreadPoolTaskRunner(max_workers=max(1, workers))
        with runner:
            # one terrain at a time: a CRF refinement starts its own Dask cluster
            terrains = {name: variant_terrain_task(campaign_dir, v) for name, v in variants.items()}
            futures = [
                runner.submit(
                    evaluate_cells_task,
                    parameters={
                        "campaign_dir": campaign_dir,
                        "terrain_dir": terrains.get(str(group[0].value), terrain_dir),
                        "cells": group,
                        "frames_every": frames_every,
                        "refiner": chosen,
                        "refiner_options": options,
                        "offsets": offsets if kind == "time-offset" else None,
                    },
                )
                for group in _groups(kind, cells)
            ]
            for fut in futures:
                for record in fut.result():
                    if record["value"] in variants:
                        record["source"] = variants[record["value"]].label
                    records.append(record)
                    if parent:
                        child = tracking.start_run(
                            experiment,
                            record["name"],
                            params={
                                k: str(record[k])
                                for k in (
                                    "kind",
                                    "factor",
                                    "value",
                                    "seed",
                                    "class_set",
                                    "refiner",
                                    "source",
                                )
                                if k in record
                            },
                            parent_run_id=parent,
                        )
                        tracking.log_metrics(
                            child,
                            {f"miou_{k}": v for k, v in record["scores"].items()}
                            | {
                                "frames": float(record["frames"]),
                                "failed": float(record["failed"]),
                            },
                        )
                        tracking.end_run(child, "FINISHED")
        status = "FINISHED"
    finally:
        if parent and status == "FAILED":
            tracking.end_run(parent, status)

    rows = aggregate(records)
    notes = [
        f"Campaign `{camp.config.name}`, "
        + ("every frame" if frames_every == 1 else f"every {frames_every}th frame")
        + " with ground truth "
        f"({records[0]['frames'] if records else 0} frames per cell); "
        + (f"refiner `{chosen}`, {class_set}." if kind != "refiner" else "unperturbed poses."),
    ]
    if variants:
        notes.append("Each cell's terrain was rebuilt from:")
        notes += [f"- `{v.name}`: {v.label}" for v in variants.values()]
        notes += [f"- {reason}" for reason in skipped]
    tolerances: dict[str, dict[str, float | None]] = {}
    if kind == "pose-error":
        notes.append(
            f"Mean over {seeds} seeds per sigma; 95 % band: Student t interval of the mean."
        )
        for factor in dict.fromkeys(r.factor for r in rows):
            tolerances[factor] = {}
            for score in ("projected", "refined"):
                s = tolerance_sigma(rows, factor, score, tolerance)
                tolerances[factor][score] = s
                unit = UNITS[factor]
                notes.append(
                    f"- {factor}, {score}: the band leaves the unperturbed mIoU by {tolerance:g} "
                    + (f"at sigma {s:g} {unit}" if s is not None else "nowhere on the grid")
                )
    title = f"{kind} on {camp.config.name}"
    table_csv = write_csv(rows, dest / "table.csv")
    table_md = write_markdown(rows, dest / "table.md", title=title, notes=notes, units=UNITS)
    plot = plot_table(rows, dest / "plot.png", title=title, units=UNITS)
    write_json(dest / "records.json", {"kind": kind, "records": records, "tolerance": tolerance,
                                       "tolerance_sigma": tolerances})  # fmt: skip
    if parent:
        tracking.log_artifacts(parent, [table_csv, table_md, plot, dest / "records.json"])
        tracking.end_run(parent, "FINISHED")
    create_markdown_artifact(markdown=table_md.read_text(), key=f"autoseg-{kind}")
    return {
        "kind": kind,
        "out": str(dest),
        "table_csv": str(table_csv),
        "table_md": str(table_md),
        "plot": str(plot),
        "cells": len(records),
        "tolerance_sigma": tolerances,
        "mlflow_run_id": parent,
        "rows": [r.__dict__ for r in rows],
    }
