"""Where the frame CRF's time goes, and its faster variants measured for speed and mIoU.

    .venv/bin/python bench/crf_speed.py profile --campaign /tmp/speed/tune --frames 8
    .venv/bin/python bench/crf_speed.py variants --campaign /tmp/speed/tune \\
        --variants "downsample=1/iterations=5,downsample=2/iterations=8,downsample=3/iterations=8"

Frames are projected once by the pipeline's ``FrameLabeler`` (``bench/frame_crf.py``'s
``project_campaign``: poses from poses.csv with the generator's EKF-like noise), in CM-6.

``profile`` times each step of :func:`autoseg.crf.dense.dense_crf` through pydensecrf's own
``startInference`` / ``stepInference`` (unary, coarse grid, lattice builds, every mean-field
iteration, upsampling, arg-max) for the ``--configs`` (``downsample:iterations``).

``variants`` runs :class:`autoseg.refine.crf.CRFRefiner` with each variant's options
(``key=value/key=value``: ``downsample``, ``upsample``, ``iterations``) on the same frames, CM-6
and CM-3 (mapped down from CM-6), and prints dataset mIoU (no safeguards), the median seconds per
frame and class set relative to the first variant, and the fraction of known pixels labelled as
the first variant labels them. ``--stride N`` takes every Nth frame. Prints the load average:
on a shared machine compare ratios within one run.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from frame_crf import project_campaign  # noqa: E402

from autoseg import classes  # noqa: E402
from autoseg.metrics import ConfusionAccumulator  # noqa: E402
from autoseg.refine.crf import CRFRefiner  # noqa: E402


def _options(variant: str) -> dict:
    """``"downsample=2/iterations=8"`` -> ``{"downsample": 2, "iterations": 8}``."""
    out = {}
    for item in filter(None, variant.split("/")):
        key, _, value = item.partition("=")
        out[key] = yaml.safe_load(value)
    return out


def _profile_frame(img: np.ndarray, proj: np.ndarray, f: int, it: int, rec: dict) -> None:
    """Time the steps of one frame's CRF at ``downsample=f`` with ``it`` iterations into ``rec``."""
    import pydensecrf.densecrf as dcrf

    from autoseg.crf.dense import pairwise_features, unary_from_probabilities
    from autoseg.crf.dense.multiscale import block_mean, coarse_params, upsample_bilinear

    ref = CRFRefiner(downsample=f, iterations=it)
    assert ref.params is not None
    marks = [("start", time.perf_counter())]

    def mark(name: str) -> None:
        marks.append((name, time.perf_counter()))

    probs, ids = ref.probabilities(proj)
    mark("unary probabilities (boundary distance transform)")
    image, params = img[None].astype(np.float32), ref.params
    if f > 1:
        probs, image, params = block_mean(probs, f), block_mean(image, f), coarse_params(params)
    mark("block means onto the coarse grid")
    c, h, w = probs.shape
    crf = dcrf.DenseCRF(h * w, c)
    crf.setUnaryEnergy(unary_from_probabilities(probs, 1e-5))
    bil, gau = pairwise_features((h, w), params, image)
    mark("-log unary, DenseCRF, setUnaryEnergy, pairwise features")
    norm, kern = dcrf.NORMALIZE_SYMMETRIC, dcrf.DIAG_KERNEL
    crf.addPairwiseEnergy(bil, compat=float(params.w1), kernel=kern, normalization=norm)
    mark("lattice build, bilateral (row, col, thermal)")
    crf.addPairwiseEnergy(gau, compat=float(params.w2), kernel=kern, normalization=norm)
    mark("lattice build, Gaussian (row, col)")
    q, t1, t2 = crf.startInference()
    mark("start of inference (softmax of the unary)")
    for _ in range(it):
        crf.stepInference(q, t1, t2)
    mark("mean field, all iterations")
    marg = np.asarray(q, dtype=np.float32).reshape(c, h, w)
    if f > 1:
        marg = upsample_bilinear(marg, f, proj.shape)
    mark("bilinear upsampling of Q")
    ids[np.argmax(marg, axis=0)]
    mark("arg-max at full resolution")
    for (_, t0), (name, t1_) in zip(marks, marks[1:], strict=False):
        rec.setdefault(name, []).append(t1_ - t0)
    rec.setdefault("total", []).append(marks[-1][1] - marks[0][1])


def profile(a: argparse.Namespace) -> None:
    frames = project_campaign(a.campaign, a.cache, a.max_frames)[: a.frames]
    configs = [tuple(int(x) for x in c.split(":")) for c in a.configs.split(",")]
    recs: dict[tuple, dict] = {c: {} for c in configs}
    for _, img, proj, _ in frames:
        for f, it in configs:
            _profile_frame(img, proj, f, it, recs[(f, it)])
    print(
        f"{len(frames)} frames of {a.campaign.name}, CM-6, {frames[0][1].shape[1]}x"
        f"{frames[0][1].shape[0]}; load {os.getloadavg()[0]:.1f}; median ms\n"
    )
    print("| step | " + " | ".join(f"downsample {f}, {it} it" for f, it in configs) + " |")
    print("|---|" + "---:|" * len(configs))
    for step in recs[configs[0]]:
        cells = [f"{1000 * np.median(recs[c][step]):.1f}" for c in configs]
        print(f"| {step} | " + " | ".join(cells) + " |")
    per = [f"{1000 * np.median(recs[c]['mean field, all iterations']) / c[1]:.1f}" for c in configs]
    print("\nms per mean-field iteration: " + ", ".join(per))


def variants(a: argparse.Namespace) -> None:
    frames = project_campaign(a.campaign, a.cache, a.max_frames)[:: a.stride]
    names = a.variants.split(",")
    refs = {v: CRFRefiner(**_options(v)) for v in names}
    sets = ("cm6", "cm3")
    downs = {cs: classes.lookup_table("cm6", cs) for cs in sets}
    rows = ["projected", *names]
    acc = {
        (r, cs): ConfusionAccumulator(classes.scheme(cs).num_classes) for r in rows for cs in sets
    }
    secs: dict[str, list[float]] = {r: [] for r in names}
    agree: dict[str, list[float]] = {r: [] for r in rows}
    for _, img, p6, t6 in frames:
        for cs in sets:
            proj, truth = downs[cs][p6], downs[cs][t6]
            out = {"projected": proj}
            for name, ref in refs.items():
                t0 = time.perf_counter()
                out[name] = ref.refine(img, proj)
                secs[name].append(time.perf_counter() - t0)
            known = proj != 255
            for name, labels in out.items():
                acc[(name, cs)].update(labels, truth)
                agree[name].append(float((labels[known] == out[names[0]][known]).mean()))
    print(
        f"{a.campaign.name}: {len(frames)} frames (every {a.stride}), load "
        f"{os.getloadavg()[0]:.1f}\n"
    )
    print("| variant | CM-6 mIoU | CM-3 mIoU | s / frame / class set | time vs first | agree |")
    print("|---|---:|---:|---:|---:|---:|")
    base = float(np.median(secs[names[0]]))
    for name in rows:
        m = float(np.median(secs[name])) if name in secs else 0.0
        print(
            f"| {name} | {acc[(name, 'cm6')].mean_iou():.4f} | {acc[(name, 'cm3')].mean_iou():.4f}"
            f" | {m:.3f} | {m / base:.2f} | {np.mean(agree[name]):.4f} |"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("profile", "variants"):
        p = sub.add_parser(name)
        p.add_argument("--campaign", type=Path, required=True)
        p.add_argument("--cache", type=Path, default=Path("/tmp/crf-speed-cache"))
        p.add_argument("--max-frames", type=int, default=0, help="per trajectory, 0 = all")
    sub.choices["profile"].add_argument("--frames", type=int, default=8)
    sub.choices["profile"].add_argument("--configs", default="1:5,2:8,3:8")
    sub.choices["variants"].add_argument("--stride", type=int, default=1)
    sub.choices["variants"].add_argument(
        "--variants", default="downsample=1/iterations=5,downsample=2,downsample=3"
    )
    a = ap.parse_args()
    profile(a) if a.cmd == "profile" else variants(a)


if __name__ == "__main__":
    main()
