"""Would more features help the confidence model?  Held-out check on the tuning campaign.

Takes every second frame of /tmp/a10/tune, alternately for fitting the model of
autoseg/confidence/ and for scoring it (kept-pixel accuracy at 80 % coverage, ECE;
Felzenszwalb, guarded, CM-6, every 7th pixel),
with the logistic model's features (``FEATURES``), plus local class agreement in 15 / 61 px windows of the projection and
31 px of the labels, plus the thermal gradient. Run: .venv/bin/python bench/confidence_features.py
"""

import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, "bench")
from fit_confidence import fit_logistic

from autoseg import thermal
from autoseg.campaign import load_campaign
from autoseg.confidence import FEATURES, base_features, pose_sigmas, stack_features
from autoseg.metrics import accuracy_at_coverage, confidence_histogram, reliability
from autoseg.outputs import read_label_png
from autoseg.pipeline import LabelSettings, campaign_labeler, frame_poses, refine_with_safeguards
from autoseg.refine.registry import make_refiner
from autoseg.site import load_prepared_terrain, prepare_terrain

camp = load_campaign("/tmp/a10/tune")
terrain, meta = load_prepared_terrain(prepare_terrain(camp, Path(tempfile.mkdtemp()) / "c"))
ref = make_refiner("felzenszwalb")
lut = camp.config.labels.lookup_table("cm6")


def local_share(labels, k):
    out = np.zeros(labels.shape, np.float32)
    for c in np.unique(labels):
        m = cv2.blur((labels == c).astype(np.float32), (k, k))
        out[labels == c] = m[labels == c]
    return out


data = {"fit": [], "eval": []}
with campaign_labeler(
    camp, terrain, meta["landcover_scheme"], LabelSettings(refiner="none")
) as lab:
    for traj in camp.trajectories:
        poses = frame_poses(camp, traj, traj.frames, terrain)
        for i, (fr, pose) in enumerate(zip(traj.frames, poses, strict=True)):
            if i % 2:
                continue
            raw = thermal.read_frame(fr.path)
            img = thermal.preprocess(raw)
            p = lab.render(pose)
            r, pur, _, _ = refine_with_safeguards(ref, img, p.projected, p.regions)
            phi = stack_features(
                base_features(
                    p.projected,
                    r,
                    regions=p.regions,
                    depth=p.depth,
                    purity=pur,
                    focal_px=lab.camera.fx,
                    sigmas=pose_sigmas(camp.config),
                    thermal=raw,
                    landcover_m=10.0,
                )
            )
            extra = [
                np.log(local_share(p.projected, 15) + 0.05),
                np.log(local_share(p.projected, 61) + 0.05),
                np.log(local_share(r, 31) + 0.05),
            ]
            g = (
                cv2.Sobel(img.astype(np.float32), cv2.CV_32F, 1, 0) ** 2
                + cv2.Sobel(img.astype(np.float32), cv2.CV_32F, 0, 1) ** 2
            )
            extra.append(np.log1p(np.sqrt(g)) / 5)
            onehot = [(r == c).astype(np.float32) for c in range(6)]
            X = (
                np.concatenate([phi, np.stack(extra), np.stack(onehot)])
                .reshape(len(phi) + len(extra) + 6, -1)
                .T
            )
            truth = lut[read_label_png(fr.label_path)].ravel()
            ok = (truth != 255) & (r.ravel() != 255)
            y = r.ravel() == truth
            data["fit" if (i // 2) % 2 == 0 else "eval"].append((X[ok][::7], y[ok][::7]))
Xf = np.concatenate([a for a, _ in data["fit"]]).astype(np.float64)
yf = np.concatenate([b for _, b in data["fit"]]).astype(float)
Xe = np.concatenate([a for a, _ in data["eval"]]).astype(np.float64)
ye = np.concatenate([b for _, b in data["eval"]])
nf = len(FEATURES)  # then 4 extra columns, then 6 class indicators
base = list(range(nf)) + list(range(nf + 4, nf + 10))
for name, cols in (
    ("current", base),
    ("+local", base + [nf, nf + 1, nf + 2]),
    ("+local+grad", list(range(nf + 10))),
):
    w = fit_logistic(Xf[:, cols], yf)
    p = 1 / (1 + np.exp(-(Xe[:, cols] @ w)))
    conf = np.rint(p * 255).astype(np.uint8)[None]
    h = confidence_histogram(conf, ye[None])
    print(
        name,
        "acc",
        ye.mean().round(3),
        "kept80",
        round(accuracy_at_coverage(h, 0.8), 3),
        "ece",
        round(reliability(h)["ece"], 3),
        np.round(w, 2),
    )
