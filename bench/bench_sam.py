"""SAM timings per 640 x 512 frame: image encoder and mask decoding (the automatic generator).

    .venv/bin/python bench/bench_sam.py            # CPU: tiny model end to end + vit_b encoder
    .venv/bin/python bench/bench_sam.py --cuda     # GPU: vit_h encoder / decoding, speed-ups

Random weights cost what real ones do in the encoder and decoder. With random weights SAM's
default filters (predicted IoU 0.88, stability 0.95) drop almost every mask, which makes the
post-processing (RLE, NMS) unrealistically cheap, so decoding is also timed with both filters at
0 ("keep-all": every one of the 3 x 32 x 32 masks is thresholded, boxed, RLE-encoded and NMSed):
an upper bound for real weights. Mask agreement between fp32 and reduced-precision encoders is
the fraction of fp32 masks that have a mask with IoU >= 0.95 in the other run (keep-all).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch  # noqa: F401  (torch before anything that may load OpenGL; see docs/sam.md)

from autoseg.refine.sam import (
    SAM_ARCHITECTURES,
    SamGenerator,
    _autocast,
    build_sam_model,
    records_to_segments,
)
from autoseg.refine.sam_tiny import TINY_POINTS_PER_SIDE, TINY_SAM, write_tiny_sam_checkpoint

H, W = 512, 640
KEEP_ALL = dict(pred_iou_thresh=0.0, stability_score_thresh=0.0)


def thermal_like(seed: int) -> np.ndarray:
    """A smooth 8-bit frame with blobs and edges (content does not change SAM's cost)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W] / 64.0
    img = 0.3 * xx + 0.2 * yy
    for _ in range(12):
        cy, cx, r = rng.uniform(0, H / 64), rng.uniform(0, W / 64), rng.uniform(0.5, 2.5)
        img += rng.uniform(-2, 2) * (np.hypot(yy - cy, xx - cx) < r)
    img = (img - img.min()) / np.ptp(img) * 255
    return (img + rng.normal(0, 3, img.shape)).clip(0, 255).astype(np.uint8)


def sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def timed(fn, device: str, repeat: int) -> float:
    """Median seconds of ``fn()`` over ``repeat`` runs after one warm-up."""
    fn()
    sync(device)
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        sync(device)
        out.append(time.perf_counter() - t)
    return statistics.median(out)


def encoder_s(gen: SamGenerator, frames: list[np.ndarray], batch: int, repeat: int) -> float:
    rgb = [np.repeat(f[..., None], 3, 2) for f in frames[:batch]]
    return timed(lambda: gen._encode(rgb), gen.device, repeat) / batch


def decode(gen: SamGenerator, frame: np.ndarray):
    """The real SamAutomaticMaskGenerator on a preset embedding: (callable, result getter)."""
    rgb = np.ascontiguousarray(np.repeat(frame[..., None], 3, 2))
    feats, sizes = gen._encode([rgb])
    box: dict = {}

    def run():
        gen._predictor.preset(rgb, feats, sizes[0])
        with torch.inference_mode(), _autocast(gen.decoder_precision, gen.device):
            recs = gen._amg.generate(rgb)
        box["seg"] = records_to_segments(recs, rgb.shape[:2])

    return run, box


def agreement(a, b) -> float:
    """Fraction of a's masks matched (IoU >= 0.95) by one of b's."""
    if a.count == 0:
        return float("nan")
    if b.count == 0:
        return 0.0
    fa = torch.as_tensor(a.masks.reshape(a.count, -1), dtype=torch.float32)
    fb = torch.as_tensor(b.masks.reshape(b.count, -1), dtype=torch.float32)
    inter = fa @ fb.T
    union = fa.sum(1)[:, None] + fb.sum(1)[None, :] - inter
    return float(((inter / union.clamp(min=1)).max(1).values >= 0.95).float().mean())


def cpu_bench(args) -> None:
    torch.set_num_threads(args.threads)
    frame = thermal_like(0)
    with tempfile.TemporaryDirectory() as tmp:
        ck = write_tiny_sam_checkpoint(Path(tmp) / "tiny.pth")
        gen = SamGenerator(
            ck, architecture=TINY_SAM, points_per_side=TINY_POINTS_PER_SIDE, device="cpu"
        )
        s = timed(lambda: gen.generate(frame), "cpu", args.repeat)
        n = gen.generate(frame).count
        print(
            f"tiny SAM ({TINY_POINTS_PER_SIDE}x{TINY_POINTS_PER_SIDE} points), CPU "
            f"{args.threads} threads: {s:.2f} s per {W}x{H} frame ({n} masks)"
        )
    model = build_sam_model(SAM_ARCHITECTURES["vit_b"])
    from segment_anything.utils.transforms import ResizeLongestSide

    x = ResizeLongestSide(1024).apply_image(np.repeat(frame[..., None], 3, 2))
    x = model.preprocess(torch.as_tensor(x).permute(2, 0, 1)[None].float())
    with torch.inference_mode():
        s = timed(lambda: model.image_encoder(x), "cpu", max(1, args.repeat - 1))
    print(f"vit_b image encoder (random weights), CPU {args.threads} threads: {s:.1f} s per frame")


def cuda_bench(args) -> None:
    frames = [thermal_like(i) for i in range(8)]
    print(f"device: {torch.cuda.get_device_name()}, torch {torch.__version__}")
    with tempfile.TemporaryDirectory() as tmp:
        torch.manual_seed(0)
        ck = Path(tmp) / f"{args.model}_random.pth"
        torch.save(build_sam_model(SAM_ARCHITECTURES[args.model]).state_dict(), ck)
        results = {}
        for prec in ("fp32", "bf16", "fp16"):
            gen = SamGenerator(
                ck,
                model_type=args.model,
                device="cuda",
                precision=prec,
                points_per_batch=64,
                **KEEP_ALL,
            )
            for b in (1, 4):
                print(
                    f"{args.model} encoder {prec:4s} batch {b}: "
                    f"{encoder_s(gen, frames, b, args.repeat) * 1e3:7.1f} ms per frame"
                )
            run, box = decode(gen, frames[0])
            run()
            results[prec] = box["seg"]
        for prec in ("bf16", "fp16"):
            agree = agreement(results["fp32"], results[prec])
            print(
                f"mask agreement fp32 vs {prec} encoder (keep-all, "
                f"{results['fp32'].count} masks): {agree:.3f}"
            )
        for thresholds, extra in (("SAM defaults", {}), ("keep-all", KEEP_ALL)):
            for ppb in (64, 256, 1024):
                for dprec in ("fp32", "bf16"):
                    gen = SamGenerator(
                        ck,
                        model_type=args.model,
                        device="cuda",
                        precision="bf16",
                        decoder_precision=dprec,
                        points_per_batch=ppb,
                        **extra,
                    )
                    run, box = decode(gen, frames[0])
                    s = timed(run, "cuda", args.repeat)
                    print(
                        f"decoding 32x32 points, {thresholds:12s} points_per_batch {ppb:4d} "
                        f"decoder {dprec}: {s * 1e3:7.1f} ms per frame "
                        f"({box['seg'].count} masks)"
                    )
        gen = SamGenerator(ck, model_type=args.model, device="cuda", batch_size=4)
        s = timed(lambda: gen.generate_batch(frames), "cuda", 1) / len(frames)
        print(
            f"end to end (defaults: bf16 encoder batch 4, fp32 decoder, 256 per batch): "
            f"{s:.3f} s per frame over {len(frames)} frames"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cuda", action="store_true", help="GPU benchmark (needs CUDA)")
    ap.add_argument("--model", default="vit_h", choices=sorted(SAM_ARCHITECTURES))
    ap.add_argument("--threads", type=int, default=2, help="CPU threads (torch.set_num_threads)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if args.cuda or torch.cuda.is_available():
        if not torch.cuda.is_available():
            raise SystemExit("--cuda given but torch sees no CUDA device")
        cuda_bench(args)
    else:
        cpu_bench(args)


if __name__ == "__main__":
    main()
