"""Fit the per-pixel confidence model (autoseg/confidence.py) on generated tuning campaigns.

The weights must never come from a campaign whose results are reported: fit on campaigns of other
seeds and sites than the ones in docs/results.md. Every frame is rendered once, the projection is
mapped to CM-6, CM-5 and CM-3, every refiner of ``--refiners`` refines it (with the safeguards),
and the features of a strided subset of pixels (every ``--stride``-th) are pooled over refiners,
so one model per class set serves every refiner. A logistic regression (Newton's method, a small
L2 penalty) is fitted per class set and written to ``autoseg/data/confidence.json``:

    .venv/bin/python bench/generate_campaigns.py tune /tmp/h10/tune
    .venv/bin/python bench/fit_confidence.py --campaign /tmp/h10/tune --write

Prints per class set the weights, the log loss and the ECE on the fitting pixels.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from autoseg import classes, thermal
from autoseg.campaign import load_campaign
from autoseg.confidence import FEATURES, features, pose_sigmas
from autoseg.outputs import read_label_png
from autoseg.pipeline import LabelSettings, campaign_labeler, frame_poses, refine_with_safeguards
from autoseg.refine.regions import Protection
from autoseg.refine.registry import make_refiner
from autoseg.site import load_prepared_terrain, prepare_terrain

SETS = ("cm6", "cm5", "cm3")
MODEL_PATH = Path(__file__).resolve().parents[1] / "autoseg" / "data" / "confidence.json"


def fit_logistic(x: np.ndarray, y: np.ndarray, l2: float = 1e-3, iters: int = 30) -> np.ndarray:
    """Weights of ``P(y=1) = sigmoid(x @ w)`` by Newton's method with an L2 penalty."""
    w = np.zeros(x.shape[1])
    n = len(y)
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-(x @ w)))
        grad = x.T @ (p - y) / n + l2 * w
        h = (x * (p * (1 - p))[:, None]).T @ x / n + l2 * np.eye(x.shape[1])
        step = np.linalg.solve(h, grad)
        w -= step
        if np.abs(step).max() < 1e-6:
            break
    return w


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", type=Path, action="append", required=True)
    parser.add_argument("--refiners", default="crf,felzenszwalb,slic,none")
    parser.add_argument("--stride", type=int, default=13)
    parser.add_argument("--write", action="store_true", help="write autoseg/data/confidence.json")
    args = parser.parse_args()

    names = args.refiners.split(",")
    refiners = {n: make_refiner(n) for n in names}
    down = {cs: classes.lookup_table("cm6", cs) for cs in SETS}
    rows: dict[str, list[np.ndarray]] = {cs: [] for cs in SETS}
    labels: dict[str, list[np.ndarray]] = {cs: [] for cs in SETS}
    ids: dict[str, list[np.ndarray]] = {cs: [] for cs in SETS}
    t_feat = []
    for campaign in args.campaign:
        camp = load_campaign(campaign)
        work = Path(tempfile.mkdtemp(prefix="autoseg-fit-"))
        terrain, meta = load_prepared_terrain(prepare_terrain(camp, work / "cache"))
        sigmas = pose_sigmas(camp.config)
        truth_luts = {cs: camp.config.labels.lookup_table(cs) for cs in SETS}
        settings = LabelSettings(refiner="none", class_set="cm6")
        with campaign_labeler(camp, terrain, meta["landcover_scheme"], settings) as labeler:
            focal = 0.5 * (labeler.camera.fx + labeler.camera.fy)
            res = abs(terrain.landcover_transform.a)
            rng = np.random.default_rng(0)
            for traj in camp.trajectories:
                poses = frame_poses(camp, traj, traj.frames, terrain)
                for frame, pose in zip(traj.frames, poses, strict=True):
                    image8 = thermal.preprocess(thermal.read_frame(frame.path))
                    proj = labeler.render(pose)
                    raw_truth = read_label_png(frame.label_path)
                    pick = np.zeros(proj.projected.size, dtype=bool)
                    pick[rng.integers(0, args.stride) :: args.stride] = True
                    for cs in SETS:
                        projected = down[cs][proj.projected]
                        truth = truth_luts[cs][raw_truth].ravel()
                        valid = pick & (truth != 255)
                        for refiner in refiners.values():
                            refined, purity, _, _ = refine_with_safeguards(
                                refiner, image8, projected, proj.regions, Protection()
                            )
                            t0 = time.perf_counter()
                            phi = features(
                                projected,
                                refined,
                                regions=proj.regions,
                                depth=proj.depth,
                                purity=purity,
                                focal_px=focal,
                                sigmas=sigmas,
                                landcover_m=res,
                            )
                            t_feat.append(time.perf_counter() - t0)
                            r = refined.ravel()
                            keep = valid & (r != 255)
                            rows[cs].append(phi.reshape(len(FEATURES), -1)[:, keep].T)
                            labels[cs].append((r[keep] == truth[keep]).astype(np.float64))
                            ids[cs].append(r[keep])
    print(f"features: median {1e3 * np.median(t_feat):.1f} ms per 640x512 frame")
    out = {
        "source": "bench/fit_confidence.py --campaign "
        + " --campaign ".join(str(c) for c in args.campaign)
        + f" --refiners {args.refiners} --stride {args.stride}",
        "features": list(FEATURES),
        "models": {},
    }
    for cs in SETS:
        scheme = classes.scheme(cs)
        x = np.concatenate(rows[cs]).astype(np.float64)
        y = np.concatenate(labels[cs])
        cid = np.concatenate(ids[cs])
        onehot = (cid[:, None] == np.asarray(scheme.ids)[None]).astype(np.float64)
        xx = np.concatenate([x, onehot], axis=1)
        w = fit_logistic(xx, y)
        p = 1.0 / (1.0 + np.exp(-(xx @ w)))
        loss = -np.mean(y * np.log(p + 1e-9) + (1 - y) * np.log(1 - p + 1e-9))
        bins = np.minimum((p * 10).astype(int), 9)
        ece = sum(
            abs(p[bins == b].mean() - y[bins == b].mean()) * (bins == b).mean()
            for b in range(10)
            if (bins == b).any()
        )
        k = len(FEATURES)
        out["models"][cs] = {
            "weights": {f: round(float(v), 4) for f, v in zip(FEATURES, w[:k], strict=True)},
            "class_weights": {
                str(c): round(float(v), 4) for c, v in zip(scheme.ids, w[k:], strict=True)
            },
            "fit": {"pixels": int(len(y)), "accuracy": float(y.mean()), "log_loss": float(loss)},
        }
        print(
            f"{cs}: {len(y)} pixels, accuracy {y.mean():.3f}, log loss {loss:.3f}, ECE "
            f"{ece:.3f}\n  weights "
            + ", ".join(f"{f} {v:+.3f}" for f, v in zip(FEATURES, w[:k], strict=True))
            + "\n  classes "
            + ", ".join(f"{n} {v:+.3f}" for n, v in zip(scheme.names, w[k:], strict=True))
        )
    if args.write:
        MODEL_PATH.write_text(json.dumps(out, indent=1) + "\n")
        print(f"written {MODEL_PATH}")


if __name__ == "__main__":
    main()
