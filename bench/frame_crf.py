"""The ``crf`` frame refiner on generated campaigns: tune its preset, and the comparison table.

Frames are projected once (the pipeline's :class:`~autoseg.pipeline.FrameLabeler`, poses from the
campaign's poses.csv, which carries the generator's EKF-like pose noise), in CM-6; every refiner
then sees the preprocessed thermal frame and the projection mapped to each class set, as the
pipeline does (``autoseg run --refiner R --class-set S``).

Tune (Optuna TPE, the boundary loss of autoseg.crf.boundary against the truth labels, the same
objective as the land cover tuning flow, averaged over ``--class-sets`` because one preset serves
every class set; study in SQLite under ``--out``; ``--start`` is the first trial), on a campaign
generated with a seed other than the evaluation one::

    .venv/bin/python bench/frame_crf.py tune --campaign /tmp/tune-s1 --trials 30 --out /tmp/ft

It writes ``<out>/thermal-frame.yaml`` (CRF parameters plus the unary's ``refiner:`` block), a
preset ``CRFRefiner(preset=<path>)`` and ``--option preset=<path>`` accept.

Table (dataset mIoU and boundary loss per refiner and class set)::

    .venv/bin/python bench/frame_crf.py table --campaign /tmp/eval-s0 [--crf-presets P1 P2]

``none`` / ``slic`` / ``felzenszwalb`` are the registry's mask generators with the vote of Alg. 1;
``crf:<preset>`` is :class:`autoseg.refine.crf.CRFRefiner` with that preset (name or path).
SAM is not in the table: the only checkpoint here is random-weight.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from autoseg import classes, thermal  # noqa: E402
from autoseg.campaign import load_campaign  # noqa: E402
from autoseg.crf.boundary import boundary_loss  # noqa: E402
from autoseg.crf.dense import save_preset  # noqa: E402
from autoseg.crf.tune import (  # noqa: E402
    FrameSample,
    evaluate_frames,
    frame_trial_values,
    suggest_frame_refiner,
)
from autoseg.metrics import ConfusionAccumulator  # noqa: E402
from autoseg.outputs import read_label_png  # noqa: E402
from autoseg.pipeline import (  # noqa: E402
    LabelSettings,
    camera_from_config,
    campaign_labeler,
    frame_poses,
)
from autoseg.refine.base import vote  # noqa: E402
from autoseg.refine.crf import CRFRefiner  # noqa: E402
from autoseg.refine.registry import make_generator  # noqa: E402
from autoseg.site import load_prepared_terrain, prepare_terrain  # noqa: E402


def project_campaign(campaign: Path, cache: Path, max_frames: int = 0) -> list[tuple]:
    """``(trajectory, image8, projected_cm6, truth_cm6)`` for every frame of ``campaign``."""
    camp = load_campaign(campaign)
    terrain, meta = load_prepared_terrain(prepare_terrain(camp, cache))
    camera, mount = camera_from_config(camp.config)
    truth_lut = camp.config.labels.lookup_table("cm6")
    out = []
    with campaign_labeler(
        camp, terrain, meta["landcover_scheme"], LabelSettings(refiner="none", class_set="cm6")
    ) as labeler:
        for traj in camp.trajectories:
            frames = traj.frames[: max_frames or None]
            for frame, pose in zip(frames, frame_poses(camp, traj, frames, terrain), strict=True):
                image8 = thermal.preprocess(thermal.read_frame(frame.path))
                projected, _ = labeler.project(pose)
                truth = truth_lut[read_label_png(frame.label_path)]
                out.append((traj.id, image8, projected, truth))
    return out


def samples_for(frames: list[tuple], class_set: str) -> list[FrameSample]:
    """Frame samples in ``class_set`` (projection and truth mapped down from CM-6)."""
    down = classes.lookup_table("cm6", class_set)
    return [FrameSample(img, down[p], down[t]) for _, img, p, t in frames]


def tune(a: argparse.Namespace) -> None:
    import optuna

    a.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    frames = project_campaign(a.campaign, a.out / "cache", a.max_frames)
    sets = {cs: samples_for(frames, cs) for cs in a.class_sets}

    def score(refiner: CRFRefiner | None) -> dict[str, float]:
        """The objective: boundary loss and mIoU averaged over the class sets."""
        rows = [
            evaluate_frames(refiner, smp, classes.scheme(cs).num_classes)
            for cs, smp in sets.items()
        ]
        return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}

    print(f"{len(frames)} frames of {a.campaign} projected in {time.perf_counter() - t0:.1f} s")
    start = CRFRefiner(preset=a.start)
    base = {"projected": score(None), "start": score(start)}
    for k, v in base.items():
        print(f"{k:>10}: boundary loss {v['boundary_loss']:.4f}  mIoU {v['miou']:.4f}")
    storage = f"sqlite:///{(a.out / 'frame-study.db').resolve()}"
    study = optuna.create_study(
        storage=storage,
        study_name=a.study,
        direction="minimize",
        load_if_exists=True,
        sampler=optuna.samplers.TPESampler(
            seed=a.seed, multivariate=True, n_startup_trials=min(10, max(2, a.trials // 3))
        ),
    )
    if not study.trials:
        study.enqueue_trial(
            frame_trial_values(
                start.params, start.min_confidence, start.max_confidence, start.boundary_width
            )
        )
    optuna.logging.set_verbosity(optuna.logging.WARNING)

    def objective(trial: optuna.Trial) -> float:
        kw = suggest_frame_refiner(trial, iterations=a.iterations)
        res = score(CRFRefiner(**kw))
        trial.set_user_attr("miou", res["miou"])
        print(
            f"trial {trial.number:3d}: boundary loss {res['boundary_loss']:.4f}  mIoU "
            f"{res['miou']:.4f}  " + " ".join(f"{k}={v:.3g}" for k, v in trial.params.items()),
            flush=True,
        )
        return res["loss"]

    study.optimize(objective, n_trials=a.trials)
    best = study.best_trial
    kw = suggest_frame_refiner(optuna.trial.FixedTrial(best.params), iterations=a.iterations)
    params = kw["params"]
    refiner = {
        k: round(float(kw[k]), 4) for k in ("min_confidence", "max_confidence", "boundary_width")
    }
    path = save_preset(
        params.with_values(extra={"refiner": refiner}),
        a.out / "thermal-frame.yaml",
        description="frame refiner, preprocessed thermal (uint8) as the only band; tuned",
        source=f"bench/frame_crf.py tune: {len(study.trials)} Optuna TPE trials, boundary loss "
        f"(mean of {'/'.join(a.class_sets)}) on {len(frames)} frames of {a.campaign.name}",
        objective="boundary",
        band_units="8-bit preprocessed thermal (0-255)",
    )
    summary = {
        "best_trial": best.number,
        "best_boundary_loss": best.value,
        "best_miou": best.user_attrs.get("miou"),
        "baselines": base,
        "params": params.to_dict(),
        "refiner": refiner,
        "trials": len(study.trials),
    }
    (a.out / "frame-tuning.json").write_text(json.dumps(summary, indent=2, default=str))
    print(
        f"best trial {best.number}: boundary loss {best.value:.4f}, mIoU "
        f"{best.user_attrs.get('miou'):.4f} -> {path}"
    )


def table(a: argparse.Namespace) -> None:
    work = Path(tempfile.mkdtemp(prefix="autoseg-frame-crf-"))
    frames = project_campaign(a.campaign, work / "cache", a.max_frames)
    camp = load_campaign(a.campaign)
    generators = {name: make_generator(name) for name in ("none", "slic", "felzenszwalb")}
    crfs = {f"crf:{p}": CRFRefiner(preset=p) for p in a.crf_presets}
    names = ["projected", *generators, *crfs]
    acc = {
        (r, cs): ConfusionAccumulator(classes.scheme(cs).num_classes)
        for r in names
        for cs in a.class_sets
    }
    bl: dict[tuple[str, str], list[float]] = {k: [] for k in acc}
    secs: dict[str, list[float]] = {r: [] for r in names[1:]}
    downs = {cs: classes.lookup_table("cm6", cs) for cs in a.class_sets}
    for _, image8, p6, t6 in frames:
        segs = {}
        for name, gen in generators.items():
            t0 = time.perf_counter()
            segs[name] = gen.generate(image8)
            secs[name].append(time.perf_counter() - t0)
        for cs in a.class_sets:
            n = classes.scheme(cs).num_classes
            proj, truth = downs[cs][p6], downs[cs][t6]
            outs = {"projected": proj}
            outs.update({name: vote(proj, s) for name, s in segs.items()})
            for name, ref in crfs.items():
                t0 = time.perf_counter()
                outs[name] = ref.refine(image8, proj)
                secs[name].append(time.perf_counter() - t0)
            for name, pred in outs.items():
                acc[(name, cs)].update(pred, truth)
                bl[(name, cs)].append(boundary_loss(pred, truth, n))
    print(
        f"campaign {camp.config.name}: {len(frames)} frames, "
        f"{camp.config.camera.width}x{camp.config.camera.height}, poses with the generator's "
        "EKF-like noise\n"
    )
    print(
        "| refiner | "
        + " | ".join(f"{cs.upper()} mIoU | {cs.upper()} boundary loss" for cs in a.class_sets)
        + " |"
    )
    print("|---|" + "---:|---:|" * len(a.class_sets))
    for name in names:
        cells = [
            f"{acc[(name, cs)].mean_iou():.3f} | {np.mean(bl[(name, cs)]):.3f}"
            for cs in a.class_sets
        ]
        print(f"| {name} | " + " | ".join(cells) + " |")
    print(
        "\nmedian seconds per frame and class set: "
        + ", ".join(f"{k} {np.median(v):.3f}" for k, v in secs.items())
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    tp = sub.add_parser("tune")
    tp.add_argument("--campaign", type=Path, required=True)
    tp.add_argument("--out", type=Path, required=True)
    tp.add_argument("--trials", type=int, default=30)
    tp.add_argument(
        "--class-sets",
        nargs="+",
        default=["cm6", "cm3"],
        help="the objective is the mean boundary loss over these class sets",
    )
    tp.add_argument("--start", default="thermal-frame", help="preset enqueued as trial 0")
    tp.add_argument("--study", default="thermal-frame")
    tp.add_argument("--iterations", type=int, default=5)
    tp.add_argument("--seed", type=int, default=0)
    tp.add_argument("--max-frames", type=int, default=0, help="per trajectory, 0 = all")
    tb = sub.add_parser("table")
    tb.add_argument("--campaign", type=Path, required=True)
    tb.add_argument("--crf-presets", nargs="+", default=["thermal-frame"])
    tb.add_argument("--class-sets", nargs="+", default=["cm6", "cm3"])
    tb.add_argument("--max-frames", type=int, default=0)
    a = ap.parse_args()
    tune(a) if a.cmd == "tune" else table(a)


if __name__ == "__main__":
    main()
