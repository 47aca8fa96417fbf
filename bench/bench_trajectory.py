"""Frames per second for a whole trajectory through the real Prefect campaign flow.

    .venv/bin/python bench/bench_trajectory.py --campaign demo/campaign --trajectory t01_along_river
    .venv/bin/python bench/bench_trajectory.py --preset small          # generates a campaign
    .venv/bin/python bench/bench_trajectory.py --campaign C --trajectory all \
        --refiners none,crf,crf:downsample=1                 # refiner options after a colon

Runs ``campaign_flow`` (embedded Prefect, MLflow off) for each refiner on one trajectory (or all),
then prints wall time, frames per second, the process's CPU seconds (all threads) per frame, the
load average and the median per-stage times from the frame records. ``NAME:KEY=VALUE/KEY=VALUE`` passes refiner options (YAML scalars), e.g.
``crf:downsample=1`` for the full-resolution frame CRF.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml


def refiner_spec(spec: str) -> tuple[str, dict]:
    """``"crf:downsample=1/iterations=8"`` -> ``("crf", {"downsample": 1, "iterations": 8})``."""
    name, _, opts = spec.partition(":")
    options = {}
    for item in filter(None, opts.split("/")):
        key, _, value = item.partition("=")
        options[key] = yaml.safe_load(value)
    return name, options


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", type=Path)
    parser.add_argument("--preset", default="small")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trajectory", default=None, help="default: the first; all: every one")
    parser.add_argument("--refiners", default="none,slic,felzenszwalb")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="autoseg-bench-traj-"))
    os.environ.setdefault("AUTOSEG_HOME", str(work / "home"))
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    campaign = args.campaign
    if campaign is None:
        from autoseg.synth import generate_campaign

        campaign = generate_campaign(work / "campaign", seed=args.seed, preset=args.preset).parent
    from autoseg.campaign import load_campaign
    from autoseg_flows.campaign import campaign_flow

    camp = load_campaign(campaign)
    ids = [t.id for t in camp.trajectories]
    trajs = ids if args.trajectory == "all" else [args.trajectory or ids[0]]
    n = sum(len(t.frames) for t in camp.trajectories if t.id in trajs)
    print(
        f"{camp.config.name} / {', '.join(trajs)}: {n} frames of "
        f"{camp.config.camera.width}x{camp.config.camera.height}, {args.workers} workers\n"
    )
    print(
        "| refiner | wall s | frames/s | CPU s / frame | load | mesh ms | render ms | preprocess ms "
        "| refine ms |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    # warm the terrain cache and Prefect's embedded server once
    campaign_flow(
        str(campaign), str(work / "warm"), refiner="none", trajectories=trajs[:1], track=False
    )
    for i, spec in enumerate(args.refiners.split(",")):
        refiner, options = refiner_spec(spec)
        out = work / f"out-{i}-{refiner}"
        load0 = os.getloadavg()[0]
        t0, cpu0 = time.perf_counter(), time.process_time()
        campaign_flow(
            str(campaign),
            str(out),
            refiner=refiner,
            refiner_options=options or None,
            trajectories=trajs,
            workers=args.workers,
            track=False,
        )
        wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
        load = 0.5 * (load0 + os.getloadavg()[0])
        recs = [
            json.loads(p.read_text()) for tr in trajs for p in (out / tr / "records").glob("*.json")
        ]
        med = {
            k: 1000 * float(np.median([r["timings"][k] for r in recs]))
            for k in ("mesh_s", "render_s", "preprocess_s", "refine_s")
        }
        print(
            f"| {spec} | {wall:.1f} | {n / wall:.2f} | {cpu / n:.3f} | {load:.1f} | "
            f"{med['mesh_s']:.1f} | "
            f"{med['render_s']:.1f} | "
            f"{med['preprocess_s']:.1f} | {med['refine_s']:.1f} |"
        )
    print(
        "\nwall time includes Prefect task scheduling, reading frames and writing all outputs; "
        "load: the 1-minute load average, mean of its values at the start and end of the run"
    )


if __name__ == "__main__":
    main()
