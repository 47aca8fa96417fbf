"""Per-frame cost of the projection: mesh build, render (GL depth + per-pixel lookup + distortion
remap), and the vote of Alg. 1 on a SLIC partition, along a 50-frame trajectory.

    .venv/bin/python bench/bench_projection.py [--frames 50] [--platform egl|osmesa]

The terrain is generated inline: 14 km x 14 km, 10 m land cover (9 classes, a river), 3 m DEM
(rolling hills, ~60 m relief), UTM zone 11 at 2.9 deg east of its central meridian. Camera 640x512
with barrel distortion, 80-120 m above ground, 20-40 deg below the horizon, rolling +-8 deg.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--frames", type=int, default=50)
parser.add_argument("--platform", default=os.environ.get("PYOPENGL_PLATFORM", "egl"))
parser.add_argument("--n-range", type=int, default=250)
parser.add_argument("--n-lateral", type=int, default=200)
args = parser.parse_args()
os.environ["PYOPENGL_PLATFORM"] = args.platform  # before anything imports OpenGL

import numpy as np  # noqa: E402
from affine import Affine  # noqa: E402
from scipy import ndimage  # noqa: E402
from skimage.segmentation import slic  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from autoseg.geo.camera import FORWARD_LOOKING_MOUNT_WXYZ, CameraModel, CameraMount  # noqa: E402
from autoseg.geo.pose import camera_poses  # noqa: E402
from autoseg.geo.rotations import quat_from_euler_zyx  # noqa: E402
from autoseg.geo.utm import MapFrame  # noqa: E402
from autoseg.refine.base import Segments, vote  # noqa: E402
from autoseg.render import LabelRenderer  # noqa: E402
from autoseg.terrain import MeshSpec, SemanticTerrain, build_mesh  # noqa: E402

rng = np.random.default_rng(0)
frame = MapFrame("EPSG:32611")
lat0, lon0 = 40.0, -114.1
e0, n0 = frame.to_map(lat0, lon0)
size = 14_000.0
x0, y1 = float(np.floor(e0 - size / 2)), float(np.floor(n0 + size / 2))


def smooth_field(n_out: int, n_coarse: int, sigma: float) -> np.ndarray:
    f = ndimage.gaussian_filter(rng.standard_normal((n_coarse, n_coarse)), sigma)
    f = (f - f.mean()) / f.std()
    return ndimage.zoom(f, n_out / n_coarse, order=1)[:n_out, :n_out]


t0 = time.perf_counter()
n_el = int(size / 3.0)
elev = (120.0 + 25.0 * smooth_field(n_el, 280, 6.0)).astype(np.float32)
n_lc = int(size / 10.0)
a = smooth_field(n_lc, 350, 3.0)
b = smooth_field(n_lc, 350, 2.0)
lc = np.select([a < -1.2, a < -0.3, a < 0.5, b > 1.0], [0, 2, 5, 6], default=1).astype(np.uint8)
rows = np.arange(n_lc)[:, None]
river = np.abs(np.arange(n_lc)[None, :] - (n_lc / 2 + 80 * np.sin(rows / 60.0))) < 8
lc[river] = 0
lc[:, : n_lc // 50] = 255  # a strip of nodata
terrain = SemanticTerrain(
    lc, Affine(10.0, 0, x0, 0, -10.0, y1), elev, Affine(3.0, 0, x0, 0, -3.0, y1), frame.crs
)
print(
    f"terrain generated in {time.perf_counter() - t0:.1f} s: land cover {lc.shape} at 10 m, "
    f"DEM {elev.shape} at 3 m"
)

camera = CameraModel(640, 512, 560.0, 560.0, 318.7, 257.2, (-0.28, 0.09, 0.0006, -0.0004, -0.01))
mount = CameraMount(FORWARD_LOOKING_MOUNT_WXYZ)
n = args.frames
s = np.linspace(0, 1, n)
lat = lat0 + 0.02 * s
lon = lon0 + 0.015 * np.sin(3 * s)
ground = terrain.sample_height(*frame.to_map(lat, lon))
h = ground + 100.0 + 20.0 * np.sin(7 * s)
yaw = np.radians(20.0 + 60.0 * s)
pitch = np.radians(-20.0 - 20.0 * (0.5 + 0.5 * np.sin(5 * s)))
roll = np.radians(8.0 * np.sin(11 * s))
q = np.stack([quat_from_euler_zyx(yaw[i], pitch[i], roll[i]) for i in range(n)])
poses = camera_poses(lat, lon, h, q, mount, frame)
spec = MeshSpec(n_range=args.n_range, n_lateral=args.n_lateral)

image = ndimage.gaussian_filter(rng.random((512, 640)), 3.0)
image = ((image - image.min()) / np.ptp(image) * 255).astype(np.uint8)
t0 = time.perf_counter()
seg = Segments(
    label_map=slic(
        np.dstack([image] * 3), n_segments=100, compactness=10, sigma=0.4, start_label=0
    ).astype(np.int32)
)
t_slic = time.perf_counter() - t0

renderer = LabelRenderer(camera)
t0 = time.perf_counter()
renderer.render(build_mesh(terrain, poses[0], camera, spec), poses[0])  # warm-up: context, caches
t_first = time.perf_counter() - t0
times = {"mesh": [], "gl_draw": [], "lookup+remap": [], "render": [], "vote": [], "total": []}
cpu = {"mesh": [], "render": [], "vote": [], "total": []}
classes = []
t_all = time.perf_counter()
for pose in poses:
    ca = time.process_time()
    ta = time.perf_counter()
    mesh = build_mesh(terrain, pose, camera, spec)
    tb = time.perf_counter()
    cb = time.process_time()
    zn_zf = renderer._draw(mesh, pose)  # the GL part alone (timed separately, then repeated)
    tc = time.perf_counter()
    cc = time.process_time()
    result = renderer.render(mesh, pose)
    td = time.perf_counter()
    cd = time.process_time()
    vote(result.labels, seg)
    te = time.perf_counter()
    ce = time.process_time()
    cpu["mesh"].append(cb - ca)
    cpu["render"].append(cd - cc)
    cpu["vote"].append(ce - cd)
    cpu["total"].append((cb - ca) + (cd - cc) + (ce - cd))
    render_t = td - tc
    times["mesh"].append(tb - ta)
    times["gl_draw"].append(tc - tb)
    times["lookup+remap"].append(max(render_t - (tc - tb), 0.0))
    times["render"].append(render_t)
    times["vote"].append(te - td)
    times["total"].append((tb - ta) + render_t + (te - td))
    classes.append(np.bincount(result.labels.ravel(), minlength=256))
wall = time.perf_counter() - t_all
renderer.close()

print(
    f"platform={args.platform} mesh {spec.n_range}x{spec.n_lateral + 1} vertices, "
    f"{2 * (spec.n_range - 1) * spec.n_lateral} triangles; pinhole render "
    f"{renderer.pinhole_size[0]}x{renderer.pinhole_size[1]} for a 640x512 raw frame"
)
print(
    f"first frame (context, caches): {t_first * 1e3:.0f} ms;  SLIC (mask generator, once): "
    f"{t_slic * 1e3:.0f} ms"
)
for key, v in times.items():
    v = np.asarray(v) * 1e3
    print(f"{key:>13}: median {np.median(v):6.1f} ms   p90 {np.percentile(v, 90):6.1f} ms")
print("CPU time of this process (all threads, incl. llvmpipe's), a load-independent view:")
for key, v in cpu.items():
    v = np.asarray(v) * 1e3
    print(f"{key:>13}: median {np.median(v):6.1f} ms   p90 {np.percentile(v, 90):6.1f} ms")
print(f"load average while running: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
tot = np.median(times["total"])
print(
    f"mesh + render + vote: median {tot * 1e3:.1f} ms -> {1.0 / tot:.1f} frames/s "
    "(render includes the GL draw, the distortion remap and the class lookup)"
)
print(f"trajectory of {n} frames (incl. the extra timing-only GL draw): {wall:.2f} s")
c = np.sum(classes, axis=0)
frac = 100 * c / c.sum()
print(f"label mix: sky {frac[254]:.1f}%, unknown {frac[255]:.1f}%, land {frac[:254].sum():.1f}%")
