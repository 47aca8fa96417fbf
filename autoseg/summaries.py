"""A trajectory's and a campaign's figures from the frames' outcomes, and their files on disk.

:func:`trajectory_summary` and :func:`campaign_metrics` are pure: outcomes in, the typed
``metrics.json`` models of :mod:`autoseg.results` out. :func:`write_trajectory_outputs` and
:func:`write_campaign_outputs` write what a run leaves beside them (per-frame mIoU plot, sample
strip, ``labels/classes.json``, legend, confusion, coverage and reliability plots; see
:mod:`autoseg.layout`). The Prefect tasks of ``autoseg_tasks.reporting`` only call these.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from autoseg import classes, thermal
from autoseg.campaign import Campaign
from autoseg.layout import OutputLayout
from autoseg.metrics import (
    CONFIDENCE_LEVELS,
    ConfusionAccumulator,
    confidence_summary,
    mean_iou,
    summarize,
)
from autoseg.outputs import read_label_png, sample_strip, write_json, write_legend, write_png_rgb
from autoseg.results import (
    KINDS,
    CampaignMetrics,
    ConfidenceSummary,
    DatasetScore,
    DegradedFrame,
    FrameCounts,
    FrameNote,
    FrameOutcome,
    KindMatrices,
    PerFrameMiou,
    TrajectoryEntry,
    TrajectoryScore,
    TrajectorySummary,
)

CLASSES_JSON = "classes.json"
"""What the label PNGs' ids mean, beside them in ``<trajectory>/labels/``."""


def write_classes_json(path: Path, scheme: classes.ClassScheme) -> Path:
    """``[{"id", "name", "color"}, ...]`` of ``scheme`` (255: ignore) at ``path``."""
    entries = [
        {"id": int(cid), "name": name, "color": "#{:02x}{:02x}{:02x}".format(*rgb)}
        for cid, name, rgb in zip(scheme.ids, scheme.names, scheme.colors, strict=True)
    ]
    entries.append({"id": 255, "name": "ignore", "color": "#000000"})
    write_json(path, {"scheme": scheme.name, "classes": entries})
    return path


def accumulate(
    outcomes: Sequence[FrameOutcome], num_classes: int
) -> dict[str, ConfusionAccumulator]:
    """Projected and refined confusion matrices summed over outcomes with ground truth."""
    acc = {k: ConfusionAccumulator(num_classes) for k in KINDS}
    for o in outcomes:
        cp, cr = o.matrices()
        if cp is not None and cr is not None:
            acc["projected"].add_matrix(cp)
            acc["refined"].add_matrix(cr)
    return acc


def confidence_histogram_of(outcomes: Sequence[FrameOutcome]) -> np.ndarray | None:
    """The confidence histograms of ``outcomes`` summed (None if no frame has one)."""
    hists = [np.asarray(o.confidence_histogram) for o in outcomes if o.confidence_histogram]
    if not hists:
        return None
    total = np.zeros((CONFIDENCE_LEVELS, 2), dtype=np.int64)
    for h in hists:
        total += h
    return total


def trajectory_summary(
    trajectory_id: str,
    class_set: str,
    outcomes: Sequence[FrameOutcome],
    skipped: Sequence[FrameNote] = (),
    *,
    max_unknown_fraction: float,
) -> TrajectorySummary:
    """One trajectory's ``metrics.json`` from its frames' outcomes (frames.csv order).

    Args:
        trajectory_id: the trajectory.
        class_set: class set the outcomes' matrices are in.
        outcomes: one per frame labelled, reused or failed.
        skipped: frames the campaign reader skipped, and why.
        max_unknown_fraction: ``quality.max_unknown_fraction``: frames above it are degraded.
    """
    scheme = classes.scheme(class_set)
    acc = accumulate(outcomes, scheme.num_classes)
    done = [o for o in outcomes if o.status in ("done", "reused")]
    failed = [o for o in outcomes if o.status == "failed"]
    degraded = [
        DegradedFrame(frame=o.stem, unknown_fraction=round(o.unknown_fraction, 4))
        for o in done
        if o.unknown_fraction is not None and o.unknown_fraction > max_unknown_fraction
    ]
    summary = TrajectorySummary(
        trajectory=trajectory_id,
        class_set=class_set,
        frames=FrameCounts(
            done=len(done),  # labelled now or reused from an earlier run with the same settings
            reused=sum(o.status == "reused" for o in done),
            failed=len(failed),
            skipped=len(skipped),
            with_ground_truth=acc["refined"].frames,
            degraded=len(degraded),  # done, but unknown on > quality.max_unknown_fraction
        ),
        failures=[FrameNote(frame=o.stem, reason=o.reason) for o in failed] + list(skipped),
        degraded=degraded,
        max_unknown_fraction=max_unknown_fraction,
    )
    with_truth = [o for o in done if o.confusion_refined is not None]
    if with_truth:
        for kind in KINDS:
            entry = summarize({trajectory_id: acc[kind]}, scheme.names)["trajectories"]
            setattr(summary, kind, TrajectoryScore.model_validate(entry[trajectory_id]))
        summary.per_frame_miou = PerFrameMiou(
            frame=[o.stem for o in with_truth],
            projected=[mean_iou(np.asarray(o.confusion_projected)) for o in with_truth],
            refined=[mean_iou(np.asarray(o.confusion_refined)) for o in with_truth],
        )
        summary.confusion = KindMatrices(
            projected=acc["projected"].matrix.tolist(), refined=acc["refined"].matrix.tolist()
        )
        hist = confidence_histogram_of(with_truth)
        if hist is not None:
            summary.confidence = ConfidenceSummary.model_validate(confidence_summary(hist))
    restored = sorted({c for o in done for c in o.restored})
    if restored:
        summary.restored_classes = [scheme.name_of(c) for c in restored if c in scheme.ids]
    return summary


def write_trajectory_outputs(
    summary: TrajectorySummary,
    outcomes: Sequence[FrameOutcome],
    camp: Campaign,
    layout: OutputLayout,
    *,
    samples: int = 4,
) -> None:
    """Write the trajectory's ``metrics.json``, per-frame mIoU plot, sample strip, classes.json.

    Args:
        summary: :func:`trajectory_summary` of ``outcomes``.
        outcomes: the frames' outcomes (their label PNGs are read for the sample strip).
        camp: the campaign (thermal frames and ground truth of the strip).
        layout: the run's output folder.
        samples: frames in the sample strip, spread evenly over the finished frames.
    """
    from autoseg.plots import per_frame_miou_plot  # matplotlib, only where a run writes plots

    tid, class_set = summary.trajectory, summary.class_set
    scheme = classes.scheme(class_set)
    if summary.per_frame_miou is not None:
        per_frame = summary.per_frame_miou
        per_frame_miou_plot(
            per_frame.frame,
            [math.nan if v is None else v for v in per_frame.projected],
            [math.nan if v is None else v for v in per_frame.refined],
            layout.per_frame_plot(tid),
            title=f"{tid}: mIoU per frame ({class_set})",
        )
    done = [o for o in outcomes if o.status in ("done", "reused")]
    if done:
        traj = next(t for t in camp.trajectories if t.id == tid)
        by_stem = {f.stem: f for f in traj.frames}
        picks = [
            done[i]
            for i in np.unique(np.linspace(0, len(done) - 1, min(samples, len(done))).astype(int))
        ]
        truth_lut = camp.config.labels.lookup_table(class_set) if camp.config.labels else None
        rows = []
        for o in picks:
            frame = by_stem[o.stem]
            image8 = thermal.preprocess(thermal.read_frame(frame.source))
            truth = None
            if truth_lut is not None and (label := frame.label_source) is not None:
                truth = truth_lut[read_label_png(label)]
            rows.append(
                sample_strip(
                    image8,
                    read_label_png(layout.projected(tid, o.stem)),
                    read_label_png(layout.labels(tid, o.stem)),
                    truth,
                    scheme,
                )
            )
        width = max(r.shape[1] for r in rows)
        rows = [
            np.pad(r, ((0, 4), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows
        ]
        write_png_rgb(layout.samples(tid), np.concatenate(rows, axis=0))
    write_json(layout.trajectory_metrics(tid), summary.to_json())
    if done:  # what the label PNGs' ids mean, beside them
        write_classes_json(layout.labels(tid, "x").parent / CLASSES_JSON, scheme)


def campaign_metrics(
    class_set: str, refiner: str, trajectories: Sequence[TrajectorySummary]
) -> CampaignMetrics:
    """The campaign's ``metrics.json`` (dataset and trajectory-averaged mIoU) from its trajectories.

    The campaign flow adds ``refiner_choice`` and the MLflow fields.
    """
    scheme = classes.scheme(class_set)
    result = CampaignMetrics(
        class_set=class_set,
        refiner=refiner,
        frames=FrameCounts(
            **{k: sum(getattr(t.frames, k) for t in trajectories) for k in FrameCounts.model_fields}
        ),
        failures={t.trajectory: t.failures for t in trajectories if t.failures},
        #: frames labelled with more unknown ground than quality.max_unknown_fraction
        degraded={t.trajectory: t.degraded for t in trajectories if t.degraded},
        trajectories={
            t.trajectory: TrajectoryEntry(
                frames=t.frames,
                projected=t.projected,
                refined=t.refined,
                mlflow_run_id=t.mlflow_run_id,
            )
            for t in trajectories
        },
    )
    with_truth = {t.trajectory: t.confusion for t in trajectories if t.confusion is not None}
    if with_truth:
        for kind in KINDS:
            mats = {tid: np.asarray(getattr(m, kind)) for tid, m in with_truth.items()}
            setattr(result, kind, DatasetScore.model_validate(summarize(mats, scheme.names)))
    hists = [np.asarray(t.confidence.histogram, np.int64) for t in trajectories if t.confidence]
    if hists:
        result.confidence = ConfidenceSummary.model_validate(
            confidence_summary(np.sum(hists, axis=0))
        )
    return result


def write_campaign_outputs(
    result: CampaignMetrics, trajectories: Sequence[TrajectorySummary], layout: OutputLayout
) -> None:
    """Write the campaign's legend, confusion-matrix, coverage and reliability plots.

    ``OUT/metrics.json`` itself is written by the flow once it has added the run-level fields.
    """
    from autoseg.plots import confusion_matrix_figure, coverage_plot, reliability_plot

    class_set, refiner = str(result.class_set), str(result.refiner)
    scheme = classes.scheme(class_set)
    write_legend(layout.legend, scheme)
    for kind in KINDS:
        score = result.score(kind)
        if score is not None:
            confusion_matrix_figure(
                np.asarray(score.confusion_matrix),
                scheme.names,
                path=layout.confusion_plot(kind),
                title=f"{kind} labels ({class_set})",
            )
    if result.confidence is not None:
        curves = {"campaign": result.confidence.coverage_curve.model_dump()}
        for t in trajectories:
            if t.confidence is not None:
                curves[t.trajectory] = t.confidence.coverage_curve.model_dump()
        coverage_plot(
            curves,
            layout.coverage_plot,
            title=f"kept-pixel accuracy against coverage ({class_set}, {refiner})",
        )
        rel = result.confidence.reliability
        reliability_plot(
            [b.model_dump() for b in rel.bins],
            layout.reliability_plot,
            ece=rel.ece,
            title=f"reliability of the confidence maps ({class_set}, {refiner})",
        )
