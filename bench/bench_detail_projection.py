"""Per-frame projection cost with and without a 1 m detail land cover layer (the CRF's refinement).

    .venv/bin/python bench/bench_detail_projection.py [--frames 40] [--detail-km 5]

Scene as in bench/bench_projection.py (14 km x 14 km 10 m land cover, 3 m DEM, 640x512 camera with
barrel distortion, 80-120 m above ground looking 20-40 deg down); the detail layer is a 1 m crf7
raster of ``--detail-km`` x ``--detail-km`` around the trajectory (255 in a strip, so the base
shows through). Frames alternate between the two terrains on one renderer; mesh + render medians.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
from affine import Affine  # noqa: E402
from scipy import ndimage  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from autoseg.geo.camera import FORWARD_LOOKING_MOUNT_WXYZ, CameraModel, CameraMount  # noqa: E402
from autoseg.geo.pose import camera_poses  # noqa: E402
from autoseg.geo.rotations import quat_from_euler_zyx  # noqa: E402
from autoseg.geo.utm import MapFrame  # noqa: E402
from autoseg.render import LabelRenderer  # noqa: E402
from autoseg.terrain import MeshSpec, SemanticTerrain, build_mesh  # noqa: E402


def smooth_field(rng, n_out: int, n_coarse: int, sigma: float) -> np.ndarray:
    f = ndimage.gaussian_filter(rng.standard_normal((n_coarse, n_coarse)), sigma)
    f = (f - f.mean()) / f.std()
    return ndimage.zoom(f, n_out / n_coarse, order=1)[:n_out, :n_out]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--detail-km", type=float, default=5.0)
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    frame = MapFrame("EPSG:32611")
    lat0, lon0 = 40.0, -114.1
    e0, n0 = frame.to_map(lat0, lon0)
    size = 14_000.0
    x0, y1 = float(np.floor(e0 - size / 2)), float(np.floor(n0 + size / 2))
    n_el, n_lc = int(size / 3.0), int(size / 10.0)
    elev = (120.0 + 25.0 * smooth_field(rng, n_el, 280, 6.0)).astype(np.float32)
    f = smooth_field(rng, n_lc, 350, 3.0)
    lc = np.select([f < -1.2, f < -0.3, f < 0.5], [0, 2, 5], default=1).astype(np.uint8)
    lt, et = Affine(10.0, 0, x0, 0, -10.0, y1), Affine(3.0, 0, x0, 0, -3.0, y1)
    base = SemanticTerrain(lc, lt, elev, et, frame.crs)
    nd = int(a.detail_km * 1000)
    t0 = time.perf_counter()
    g = smooth_field(rng, nd, 500, 2.0)
    detail = np.select([g < -1.0, g < 0.0, g < 0.8], [0, 2, 3], default=5).astype(np.uint8)
    detail[:, : nd // 10] = 255
    dx0, dy1 = float(np.floor(e0 - 1000.0)), float(np.floor(n0 + nd - 1000.0))
    fine = SemanticTerrain(lc, lt, elev, et, frame.crs, detail, Affine(1.0, 0, dx0, 0, -1.0, dy1))
    t_gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    _ = fine.known_detail
    t_known = time.perf_counter() - t0

    dist = (-0.28, 0.09, 0.0006, -0.0004, -0.01)
    camera = CameraModel(640, 512, 560.0, 560.0, 318.7, 257.2, dist)
    mount = CameraMount(FORWARD_LOOKING_MOUNT_WXYZ)
    s = np.linspace(0, 1, a.frames)
    lat = lat0 + 0.02 * s
    lon = lon0 + 0.015 * np.sin(3 * s)
    h = base.sample_height(*frame.to_map(lat, lon)) + 100.0 + 20.0 * np.sin(7 * s)
    yaw = np.radians(20.0 + 60.0 * s)
    pitch = np.radians(-20.0 - 20.0 * (0.5 + 0.5 * np.sin(5 * s)))
    roll = np.radians(8.0 * np.sin(11 * s))
    q = np.stack([quat_from_euler_zyx(yaw[i], pitch[i], roll[i]) for i in range(a.frames)])
    poses = camera_poses(lat, lon, h, q, mount, frame)
    spec = MeshSpec()
    times: dict[str, list[float]] = {"base": [], "detail": []}
    detail_px = []
    with LabelRenderer(camera) as renderer:
        renderer.render(build_mesh(base, poses[0], camera, spec), poses[0])  # warm-up
        for pose in poses:
            for name, terrain in (("base", base), ("detail", fine)):
                t0 = time.perf_counter()
                out = renderer.render(build_mesh(terrain, pose, camera, spec), pose)
                times[name].append(time.perf_counter() - t0)
                if name == "detail":
                    detail_px.append(np.isin(out.labels, (3,)).mean())
    print(
        f"detail layer {nd} x {nd} px at 1 m ({detail.nbytes / 2**20:.0f} MiB), generated in "
        f"{t_gen:.1f} s; known_detail (once per terrain): {t_known * 1e3:.0f} ms"
    )
    for name, v in times.items():
        v = np.asarray(v) * 1e3
        print(
            f"mesh + render, {name:>6} terrain: median {np.median(v):6.1f} ms   "
            f"p90 {np.percentile(v, 90):6.1f} ms"
        )
    d = np.asarray(times["detail"]) - np.asarray(times["base"])
    print(
        f"per-frame cost of the detail layer: median {np.median(d) * 1e3:+.1f} ms; frames show "
        f"the detail-only class on {100 * np.mean(detail_px):.0f}% of pixels on average"
    )
    print(f"load average: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
