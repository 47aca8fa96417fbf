"""Projected vs refined mIoU per refiner and class set on a generated campaign (the docs table).

Each frame is rendered once; the projection is mapped to CM-6, CM-5 and CM-3, each mask generator
segments the preprocessed frame once, and the vote runs per class set, so the table costs one
render and one segmentation per frame and refiner. Run from the repository root:

    .venv/bin/python bench/refiner_table.py --preset demo --seed 0        # generates if needed
    .venv/bin/python bench/refiner_table.py --campaign demo/campaign

Prints a markdown table (dataset mIoU / trajectory-averaged mIoU) and per-stage times.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from autoseg import classes, thermal
from autoseg.campaign import load_campaign
from autoseg.metrics import ConfusionAccumulator, summarize
from autoseg.outputs import read_label_png
from autoseg.pipeline import LabelSettings, camera_from_config, campaign_labeler, frame_poses
from autoseg.refine.base import MaskGenerator, vote
from autoseg.refine.registry import VoteRefiner, make_refiner
from autoseg.site import load_prepared_terrain, prepare_terrain

SETS = ("cm6", "cm5", "cm3")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", type=Path, help="campaign folder (default: generate one)")
    parser.add_argument("--preset", default="small")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--refiners", default="none,slic,felzenszwalb,crf")
    parser.add_argument("--max-frames", type=int, default=0, help="per trajectory, 0 = all")
    args = parser.parse_args()

    work = Path(tempfile.mkdtemp(prefix="autoseg-table-"))
    campaign = args.campaign
    if campaign is None:
        from autoseg.synth import generate_campaign

        campaign = generate_campaign(work / "campaign", seed=args.seed, preset=args.preset).parent
    camp = load_campaign(campaign)
    terrain, meta = load_prepared_terrain(prepare_terrain(camp, work / "cache"))
    camera, mount = camera_from_config(camp.config)
    refiners = args.refiners.split(",")
    # mask generators segment once per frame and vote per class set; label refiners (crf) run per set
    generators = {}
    for name in refiners:
        r = make_refiner(name)
        generators[name] = r.generator if isinstance(r, VoteRefiner) else r
    truth_luts = {cs: camp.config.labels.lookup_table(cs) for cs in SETS}
    down = {cs: classes.lookup_table("cm6", cs) for cs in SETS}
    acc = {
        (r, cs, t.id): ConfusionAccumulator(classes.scheme(cs).num_classes)
        for r in ["projected", *refiners]
        for cs in SETS
        for t in camp.trajectories
    }
    times: dict[str, list[float]] = {"project": [], **{r: [] for r in refiners}}
    with campaign_labeler(
        camp, terrain, meta["landcover_scheme"], LabelSettings(refiner="none", class_set="cm6")
    ) as labeler:
        for traj in camp.trajectories:
            frames = traj.frames[: args.max_frames or None]
            poses = frame_poses(camp, traj, frames, terrain)
            for frame, pose in zip(frames, poses, strict=True):
                image8 = thermal.preprocess(thermal.read_frame(frame.path))
                t0 = time.perf_counter()
                projected6, _ = labeler.project(pose)
                times["project"].append(time.perf_counter() - t0)
                raw_truth = read_label_png(frame.label_path)
                projected = {cs: down[cs][projected6] for cs in SETS}
                truth = {cs: truth_luts[cs][raw_truth] for cs in SETS}
                for cs in SETS:
                    acc[("projected", cs, traj.id)].update(projected[cs], truth[cs])
                for name, gen in generators.items():
                    t0 = time.perf_counter()
                    if isinstance(gen, MaskGenerator):
                        segments = gen.generate(image8)
                        refined = {cs: vote(projected[cs], segments) for cs in SETS}
                    else:
                        refined = {cs: gen.refine(image8, projected[cs]) for cs in SETS}
                    times[name].append(time.perf_counter() - t0)
                    for cs in SETS:
                        acc[(name, cs, traj.id)].update(refined[cs], truth[cs])
    n_frames = len(times["project"])
    print(
        f"campaign {camp.config.name}: {len(camp.trajectories)} trajectories, {n_frames} frames, "
        f"{camera.width}x{camera.height}\n"
    )
    print("| labels | " + " | ".join(f"{cs.upper()} dataset / traj-avg" for cs in SETS) + " |")
    print("|---|" + "---:|" * len(SETS))
    for r in ["projected", *refiners]:
        cells = []
        for cs in SETS:
            s = summarize(
                {t.id: acc[(r, cs, t.id)] for t in camp.trajectories}, classes.scheme(cs).names
            )
            cells.append(f"{s['dataset_miou']:.3f} / {s['trajectory_averaged_miou']:.3f}")
        label = "projected (none)" if r == "projected" else f"refined: {r}"
        if r != "none":
            print(f"| {label} | " + " | ".join(cells) + " |")
    print(
        "\nmedian seconds per frame (crf: all three class sets): "
        + ", ".join(f"{k} {np.median(v):.3f}" for k, v in times.items())
    )
    s6 = summarize(
        {t.id: acc[("projected", "cm6", t.id)] for t in camp.trajectories},
        classes.scheme("cm6").names,
    )
    print(
        "projected CM-6 per-class IoU: "
        + ", ".join(f"{k} {v:.3f}" for k, v in s6["iou"].items() if v is not None)
    )


if __name__ == "__main__":
    main()
