"""Fit the per-pixel confidence model (autoseg/confidence/) on generated tuning campaigns.

The weights must never come from a campaign whose results are reported: fit on campaigns of other
seeds and sites than the ones in docs/results.md. Every frame is rendered once, the projection is
mapped to CM-6, CM-5 and CM-3, every refiner of ``--refiners`` refines it as ``autoseg run`` does
(with the safeguards and the horizon band of the campaign's attitude sigma), and the features of a
strided subset of pixels (every ``--stride``-th) are pooled over refiners, so one model per class
set serves every refiner. Per class set, an additive model of lookup tables
(:class:`autoseg.confidence.TableModel`: one table per term of :data:`TERMS`, one row per class;
fitted by :func:`fit_tables`, block Newton steps with a smoothness penalty along the bins) is
fitted and written to ``autoseg/data/confidence.json``; the earlier logistic model over the same
features (:func:`fit_logistic`) is fitted alongside for the held-out comparison only:

    .venv/bin/python bench/generate_campaigns.py tune /tmp/a10/tune
    .venv/bin/python bench/fit_confidence.py --campaign /tmp/a10/tune --cache /tmp/a10/cache --write

Prints per class set the weights, the log loss and the ECE on the fitting pixels, and a held-out
check: a model fitted on the even frames of every trajectory, scored on the odd ones (all pixels
with ground truth, unknown labels at confidence 0): pixel accuracy, kept-pixel accuracy at 80 %
coverage and ECE (10 bins), per refiner, of the tables (also written into the model file) and of
the logistic model.

``--score CAMPAIGN`` scores the shipped model instead (nothing is fitted): per refiner and class
set, the uint8 confidence maps of every frame as ``autoseg run`` writes them, against the ground
truth (pixel accuracy / kept-pixel accuracy at 80 % coverage / ECE, as ``autoseg.metrics``
computes them for the report), and the labels' dataset / trajectory-averaged mIoU (confidence
never changes a label: these equal bench/refiner_table.py's guarded rows):

    .venv/bin/python bench/fit_confidence.py --score /tmp/a10/demo --cache /tmp/a10/cache --refiners crf

``--plots DIR`` also writes, per refiner, the CM-6 coverage curve (campaign and trajectories) and
reliability diagram as ``autoseg run`` draws them (``DIR/coverage-<refiner>-cm6.png``,
``DIR/reliability-<refiner>-cm6.png``).

``--cache DIR`` keeps every frame's render, refinements and raw thermal frame in
``DIR/<campaign folder name>/`` (npz), so a refit with other features does not refine again.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from autoseg import classes, thermal
from autoseg.campaign import load_campaign
from autoseg.confidence import (
    BASE_FEATURES,
    FEATURES,
    Axis,
    PoseSigmas,
    TableModel,
    TableTerm,
    base_features,
    confidence_map,
    model_for,
    pose_sigmas,
    stack_features,
)
from autoseg.metrics import (
    ConfusionAccumulator,
    accuracy_at_coverage,
    confidence_histogram,
    confidence_summary,
    reliability,
    summarize,
)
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


TERMS: tuple[tuple[tuple[tuple[str, int], ...], bool], ...] = (
    ((("z_projected", 24),), True),
    ((("z_refined", 24),), True),
    ((("agree", 2),), True),
    ((("purity", 16),), True),
    ((("log_range", 16),), True),
    ((("sky", 2),), True),
    ((("thermal_posterior", 32),), True),
    ((("thermal_margin", 32),), True),
    ((("thermal_contrast_31", 24),), True),
    ((("thermal_contrast_63", 24),), True),
    ((("thermal_posterior", 12), ("thermal_margin", 12)), True),
    ((("z_projected", 12), ("agree", 2)), True),
)
"""The table model's terms: ``((feature, bins), ...), by class``."""

SMOOTH = 30.0
"""Penalty on the squared difference of neighbouring cells, in units of pixel Hessian weight."""

RIDGE = 1.0
"""Penalty on the squared cell values (keeps empty cells at 0)."""


def _ranges(x: dict[str, np.ndarray]) -> dict[str, tuple[float, float]]:
    """Per feature, the bin range: the 0.1-99.9 % of the fitting pixels ([0, 1] for 0/1 ones)."""
    out = {}
    for f in BASE_FEATURES:
        v = x[f][:: max(1, len(x[f]) // 200_000)]
        if f in ("agree", "sky"):
            out[f] = (0.0, 1.0)
            continue
        lo, hi = np.percentile(v, (0.1, 99.9))
        if f == "purity":
            hi = 1.0
        out[f] = (round(float(lo), 4), round(float(max(hi, lo + 1e-3)), 4))
    return out


def _penalty(axes: tuple[Axis, ...]) -> np.ndarray:
    """``SMOOTH x`` the graph Laplacian of neighbouring cells of one row ``+ RIDGE x I``."""
    shape = tuple(a.bins for a in axes)
    n = int(np.prod(shape))
    lap = np.zeros((n, n))
    grid = np.arange(n).reshape(shape)
    for ax in range(len(shape)):
        a = np.take(grid, np.arange(shape[ax] - 1), axis=ax).ravel()
        b = np.take(grid, np.arange(1, shape[ax]), axis=ax).ravel()
        lap[a, a] += 1
        lap[b, b] += 1
        lap[a, b] -= 1
        lap[b, a] -= 1
    return SMOOTH * lap + RIDGE * np.eye(n)


def fit_tables(
    x: dict[str, np.ndarray],
    y: np.ndarray,
    labels: np.ndarray,
    class_ids: tuple[int, ...],
    ranges: dict[str, tuple[float, float]],
    sweeps: int = 8,
) -> TableModel:
    """A :class:`TableModel` of :data:`TERMS` fitted to ``y`` (1: the label is right).

    Backfitting: each sweep makes one penalised Newton step per term (its cells are disjoint, so
    the Hessian of one term is diagonal; the smoothness penalty couples neighbouring cells), then
    one for the bias. ``x``: the base features of the fitting pixels (1-D each); ``labels``: their
    class ids.
    """
    model = TableModel(0.0, class_ids, ())
    slot = model.slots(labels)
    terms: list[TableTerm] = []
    idx: list[np.ndarray] = []
    pens: list[np.ndarray] = []
    for spec, by_class in TERMS:
        axes = tuple(Axis(f, *ranges[f], bins) for f, bins in spec)
        rows = len(class_ids) + 1 if by_class else 1
        term = TableTerm(axes, np.zeros((rows, int(np.prod([a.bins for a in axes])))), by_class)
        i = term.cell(x)
        if by_class:
            i = i + slot * np.int32(term.cells)
        terms.append(term)
        idx.append(i)
        pens.append(_penalty(axes))
    ybar = float(np.clip(y.mean(), 1e-4, 1 - 1e-4))
    bias = float(np.log(ybar / (1 - ybar)))
    eta = np.full(len(y), bias)
    tables = [np.zeros(t.table.size) for t in terms]
    for _ in range(sweeps):
        for k, i in enumerate(idx):
            p = 1.0 / (1.0 + np.exp(-eta))
            pen, tab = pens[k], tables[k].reshape(-1, len(pens[k]))
            g = np.bincount(i, p - y, tab.size).reshape(tab.shape) + tab @ pen
            h = np.bincount(i, p * (1 - p), tab.size).reshape(tab.shape)
            step = np.stack(
                [np.linalg.solve(np.diag(hr) + pen, gr) for hr, gr in zip(h, g, strict=True)]
            )
            tables[k] -= step.ravel()
            eta -= step.ravel()[i]
        p = 1.0 / (1.0 + np.exp(-eta))
        db = (p - y).sum() / max((p * (1 - p)).sum(), 1e-9)
        bias -= db
        eta -= db
    return TableModel(
        bias,
        class_ids,
        tuple(
            TableTerm(t.axes, tab.reshape(t.table.shape).astype(np.float32), t.by_class)
            for t, tab in zip(terms, tables, strict=True)
        ),
    )


def table_probability(
    model: TableModel, x: dict[str, np.ndarray], labels: np.ndarray
) -> np.ndarray:
    """The table model's probability of 1-D feature columns (float64)."""
    return 1.0 / (1.0 + np.exp(-np.clip(model.logit(x, labels).astype(np.float64), -30, 30)))


def _rounded(check: dict[str, tuple[float, float, float]]) -> dict[str, dict[str, float]]:
    """Held-out ``(accuracy, kept 80 %, ECE)`` per refiner as the model file stores them."""
    return {
        n: {"accuracy": round(a, 4), "kept_80": round(k80, 4), "ece": round(e, 4)}
        for n, (a, k80, e) in check.items()
    }


def scores(p: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """``(accuracy, accuracy of the 80 % most confident, ECE over 10 bins)`` of pixels."""
    order = np.argsort(-p, kind="stable")
    kept = y[order[: int(0.8 * len(p))]].mean()
    bins = np.minimum((p * 10).astype(int), 9)
    ece = sum(
        abs(p[bins == b].mean() - y[bins == b].mean()) * (bins == b).mean()
        for b in range(10)
        if (bins == b).any()
    )
    return float(y.mean()), float(kept), float(ece)


def _cached(path: Path | None, names: list[str]) -> dict | None:
    """A cached frame's inputs if it holds every refiner of ``names``, else None."""
    if path is None or not path.exists():
        return None
    with np.load(path) as z:
        if all(f"{n}_{cs}" in z.files for n in names for cs in SETS):
            return {k: z[k] for k in z.files}
    return None


def _render_and_refine(labeler, frame, pose, refiners: dict, attitude_px: float) -> dict:  # noqa: ANN001
    """One frame's render, raw thermal frame and guarded refinements (see :func:`frame_inputs`)."""
    raw = thermal.read_frame(frame.path)
    image8 = thermal.preprocess(raw)
    proj = labeler.render(pose)
    d = {
        "raw": raw,
        "proj": proj.projected,
        "regions": proj.regions,
        "depth": proj.depth,
        "truth": read_label_png(frame.label_path),
        "focal": np.float64(0.5 * (labeler.camera.fx + labeler.camera.fy)),
    }
    for cs in SETS:
        projected = classes.lookup_table("cm6", cs)[proj.projected]
        for n, refiner in refiners.items():
            labels, purity, _, _ = refine_with_safeguards(
                refiner, image8, projected, proj.regions, Protection(), attitude_px=attitude_px
            )
            d[f"{n}_{cs}"] = labels
            if purity is not None:
                d[f"{n}_{cs}_pur"] = purity.astype(np.float16)
    return d


def frame_inputs(
    campaign: Path, names: list[str], cache: Path | None, every: int = 1
) -> Iterator[tuple[str, int, dict]]:
    """``(trajectory id, frame index, inputs)`` of every frame: what the confidence map needs.

    ``inputs``: ``raw`` frame, ``proj`` (CM-6 projection), ``regions``, ``depth``, ``truth`` (the
    label PNG's ids), ``focal``, ``res`` (land cover metres), ``sig`` (position m, attitude deg),
    and per refiner and class set ``<refiner>_<set>`` (guarded labels) and ``<refiner>_<set>_pur``
    (vote purity, voting refiners only). Read from ``cache`` where every refiner is there.
    Only every ``every``-th frame of each trajectory.
    """
    camp = load_campaign(campaign)
    folder = None if cache is None else cache / campaign.resolve().name
    todo = []
    for traj in camp.trajectories:
        for i, frame in enumerate(traj.frames):
            if i % every:
                continue
            path = None if folder is None else folder / f"{traj.id}__{frame.stem}.npz"
            d = _cached(path, names)
            if d is not None:
                yield traj.id, i, d
            else:
                todo.append((traj, i, frame, path))
    if not todo:
        return
    refiners = {n: make_refiner(n) for n in names}
    work = Path(tempfile.mkdtemp(prefix="autoseg-fit-"))
    terrain, meta = load_prepared_terrain(prepare_terrain(camp, work / "cache"))
    sigmas = pose_sigmas(camp.config)
    settings = LabelSettings(refiner="none", class_set="cm6")
    with campaign_labeler(camp, terrain, meta["landcover_scheme"], settings) as labeler:
        focal = 0.5 * (labeler.camera.fx + labeler.camera.fy)
        attitude_px = float(focal * np.deg2rad(sigmas.attitude_deg))
        for traj in camp.trajectories:
            mine = [t for t in todo if t[0] is traj]
            if not mine:
                continue
            poses = frame_poses(camp, traj, [t[2] for t in mine], terrain)
            for (_, i, frame, path), pose in zip(mine, poses, strict=True):
                d = _render_and_refine(labeler, frame, pose, refiners, attitude_px)
                d["res"] = np.float64(abs(terrain.landcover_transform.a))
                d["sig"] = np.array([sigmas.position_m, sigmas.attitude_deg])
                if path is not None:
                    path.parent.mkdir(parents=True, exist_ok=True)
                    np.savez_compressed(path, **d)
                yield traj.id, i, d


def frame_features(d: dict, name: str, cs: str) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """``(base features, guarded labels)`` of one cached frame."""
    labels = d[f"{name}_{cs}"]
    purity = d.get(f"{name}_{cs}_pur")
    projected = classes.lookup_table("cm6", cs)[d["proj"]]
    phi = base_features(
        projected,
        labels,
        regions=d["regions"],
        depth=d["depth"],
        purity=None if purity is None else purity.astype(np.float32),
        focal_px=float(d["focal"]),
        sigmas=PoseSigmas(*(float(v) for v in d["sig"])),
        thermal=d["raw"],
        landcover_m=float(d["res"]),
    )
    return phi, labels


def write_plots(
    plots: Path, names: list[str], trajectories: list[str], hists: dict, traj_hists: dict
) -> None:
    """Per refiner, the CM-6 coverage curves (campaign, trajectories) and reliability diagram."""
    from autoseg.plots import coverage_plot, reliability_plot

    plots.mkdir(parents=True, exist_ok=True)
    for n in names:
        curves = {"campaign": confidence_summary(hists[(n, "cm6")])["coverage_curve"]}
        for t in trajectories:
            curves[t] = confidence_summary(traj_hists[(n, "cm6", t)])["coverage_curve"]
        coverage_plot(
            curves,
            plots / f"coverage-{n}-cm6.png",
            title=f"kept-pixel accuracy against coverage (cm6, {n})",
        )
        rel = reliability(hists[(n, "cm6")])
        reliability_plot(
            rel["bins"],
            plots / f"reliability-{n}-cm6.png",
            ece=rel["ece"],
            title=f"reliability of the confidence maps (cm6, {n})",
        )
    print(f"plots written to {plots}")


def score(
    campaign: Path, names: list[str], cache: Path | None, every: int = 1, plots: Path | None = None
) -> None:
    """Print the shipped model's scores and the labels' mIoU on ``campaign``."""
    camp = load_campaign(campaign)
    luts = {cs: camp.config.labels.lookup_table(cs) for cs in SETS}
    models = {cs: model_for(cs) for cs in SETS}
    hists = {(n, cs): np.zeros((256, 2), np.int64) for n in names for cs in SETS}
    traj_hists = {
        (n, cs, t.id): np.zeros((256, 2), np.int64)
        for n in names
        for cs in SETS
        for t in camp.trajectories
    }
    acc = {
        (n, cs, t.id): ConfusionAccumulator(classes.scheme(cs).num_classes)
        for n in names
        for cs in SETS
        for t in camp.trajectories
    }
    t_conf = []
    n_frames = 0
    for traj_id, _, d in frame_inputs(campaign, names, cache, every):
        n_frames += 1
        for cs in SETS:
            truth = luts[cs][d["truth"]]
            for n in names:
                labels = d[f"{n}_{cs}"]
                purity = d.get(f"{n}_{cs}_pur")
                t0 = time.perf_counter()
                conf = confidence_map(
                    classes.lookup_table("cm6", cs)[d["proj"]],
                    labels,
                    regions=d["regions"],
                    depth=d["depth"],
                    purity=None if purity is None else purity.astype(np.float32),
                    focal_px=float(d["focal"]),
                    sigmas=PoseSigmas(*(float(v) for v in d["sig"])),
                    model=models[cs],
                    thermal=d["raw"],
                    landcover_m=float(d["res"]),
                )
                t_conf.append(time.perf_counter() - t0)
                h = confidence_histogram(conf, labels == truth, truth != 255)
                hists[(n, cs)] += h
                traj_hists[(n, cs, traj_id)] += h
                acc[(n, cs, traj_id)].update(labels, truth)
    print(
        f"campaign {camp.config.name} ({campaign}): {n_frames} frames (every {every}-th); "
        f"model {models['cm6'].source}"
    )
    print(f"confidence map: median {1e3 * np.median(t_conf):.1f} ms per frame")
    print(
        "| refiner (guarded) | "
        + " | ".join(f"{cs.upper()} acc. all / kept 80 % / ECE" for cs in SETS)
        + " | "
        + " | ".join(f"{cs.upper()} mIoU dataset / traj-avg" for cs in SETS)
        + " |"
    )
    print("|---|" + "---:|" * (2 * len(SETS)))
    for n in names:
        cells = []
        for cs in SETS:
            h = hists[(n, cs)]
            cells.append(
                f"{h[:, 1].sum() / h.sum():.3f} / {accuracy_at_coverage(h, 0.8):.3f} / "
                f"{reliability(h)['ece']:.3f}"
            )
        for cs in SETS:
            s = summarize(
                {t.id: acc[(n, cs, t.id)] for t in camp.trajectories}, classes.scheme(cs).names
            )
            cells.append(f"{s['dataset_miou']:.3f} / {s['trajectory_averaged_miou']:.3f}")
        print(f"| {n} | " + " | ".join(cells) + " |")
    for n in names:
        rel = reliability(hists[(n, "cm6")])
        print(
            f"reliability {n} CM-6 (predicted -> observed): "
            + ", ".join(f"{b['predicted']:.2f} -> {b['observed']:.2f}" for b in rel["bins"])
        )
        for cs in SETS:
            print(
                f"kept 80 % per trajectory, {n} {cs.upper()}: "
                + ", ".join(
                    f"{t.id} {accuracy_at_coverage(traj_hists[(n, cs, t.id)], 0.8):.3f}"
                    for t in camp.trajectories
                )
            )
    if plots is not None:
        write_plots(plots, names, [t.id for t in camp.trajectories], hists, traj_hists)


def fit(args: argparse.Namespace, names: list[str]) -> None:  # noqa: C901, PLR0915
    """Fit the model on ``args.campaign`` and print (and with ``--write``, write) it."""
    cols: dict[str, dict[str, list[np.ndarray]]] = {
        cs: {f: [] for f in BASE_FEATURES} for cs in SETS
    }
    labels: dict[str, list[np.ndarray]] = {cs: [] for cs in SETS}
    ids: dict[str, list[np.ndarray]] = {cs: [] for cs in SETS}
    odd: dict[str, list[np.ndarray]] = {cs: [] for cs in SETS}  # held-out frame?
    which: dict[str, list[np.ndarray]] = {cs: [] for cs in SETS}  # refiner index
    t_feat = []
    rng = np.random.default_rng(0)
    for campaign in args.campaign:
        truth_luts = {cs: load_campaign(campaign).config.labels.lookup_table(cs) for cs in SETS}
        for _, i, d in frame_inputs(campaign, names, args.cache):
            pick = np.zeros(d["proj"].size, dtype=bool)
            pick[rng.integers(0, args.stride) :: args.stride] = True
            for cs in SETS:
                truth = truth_luts[cs][d["truth"]].ravel()
                for k, name in enumerate(names):
                    t0 = time.perf_counter()
                    phi, refined = frame_features(d, name, cs)
                    t_feat.append(time.perf_counter() - t0)
                    r = refined.ravel()
                    valid = pick & (truth != 255)
                    for f in BASE_FEATURES:
                        cols[cs][f].append(phi[f].ravel()[valid])
                    labels[cs].append((r[valid] == truth[valid]).astype(np.float64))
                    ids[cs].append(r[valid])
                    odd[cs].append(np.full(int(valid.sum()), i % 2 == 1))
                    which[cs].append(np.full(int(valid.sum()), k))
    print(f"features: median {1e3 * np.median(t_feat):.1f} ms per frame")
    out: dict = {
        "version": 2,
        "source": "bench/fit_confidence.py --campaign "
        + " --campaign ".join(str(c) for c in args.campaign)
        + f" --refiners {args.refiners} --stride {args.stride}",
        "features": list(BASE_FEATURES),
        "models": {},
    }
    for cs in SETS:
        t0 = time.perf_counter()
        scheme = classes.scheme(cs)
        class_ids = tuple(int(c) for c in scheme.ids)
        x = {f: np.concatenate(cols[cs][f]) for f in BASE_FEATURES}
        cols[cs] = {}
        cid = np.concatenate(ids[cs])
        y = np.concatenate(labels[cs])
        held, ref_k = np.concatenate(odd[cs]), np.concatenate(which[cs])
        # unknown labels have confidence 0: scored (always wrong), never fitted
        known = cid != 255
        fit_even = known & ~held
        ranges = _ranges({f: v[known] for f, v in x.items()})
        m_even = fit_tables(
            {f: v[fit_even] for f, v in x.items()}, y[fit_even], cid[fit_even], class_ids, ranges
        )
        p_odd = table_probability(m_even, {f: v[held] for f, v in x.items()}, cid[held])
        p_odd[~known[held]] = 0.0
        # the logistic model over the same features and split, for comparison
        xx = np.concatenate(
            [
                stack_features({f: v[:, None] for f, v in x.items()})[:, :, 0].T.astype(np.float64),
                (cid[:, None] == np.asarray(class_ids)[None]).astype(np.float64),
            ],
            axis=1,
        )
        w_even = fit_logistic(xx[fit_even], y[fit_even])
        q_odd = np.where(known[held], 1.0 / (1.0 + np.exp(-(xx[held] @ w_even))), 0.0)
        xx_all = xx
        del xx
        check, check_lr = {}, {}
        for k, name in enumerate(names):
            m = ref_k[held] == k
            check[name] = scores(p_odd[m], y[held][m])
            check_lr[name] = scores(q_odd[m], y[held][m])
        # the kind shipped per class set: the better held-out crf kept-pixel accuracy at 80 %
        tables = check[names[0]][1] >= check_lr[names[0]][1]
        if tables:
            x = {f: v[known] for f, v in x.items()}
            y, cid = y[known], cid[known]
            model = fit_tables(x, y, cid, class_ids, ranges)
            p = table_probability(model, x, cid)
            entry = model.to_json()
        else:
            xx = xx_all[known]
            y = y[known]
            w = fit_logistic(xx, y)
            p = 1.0 / (1.0 + np.exp(-(xx @ w)))
            k = len(FEATURES)
            entry = {
                "weights": {f: round(float(v), 4) for f, v in zip(FEATURES, w[:k], strict=True)},
                "class_weights": {
                    str(c): round(float(v), 4) for c, v in zip(class_ids, w[k:], strict=True)
                },
            }
            del xx
        loss = -np.mean(y * np.log(p + 1e-9) + (1 - y) * np.log(1 - p + 1e-9))
        _, _, ece = scores(p, y)
        entry["fit"] = {
            "pixels": int(len(y)),
            "accuracy": round(float(y.mean()), 4),
            "log_loss": round(float(loss), 4),
            "ece": round(float(ece), 4),
            "smooth": SMOOTH,
            "ridge": RIDGE,
            "kind": "tables" if tables else "logistic",
            # the shipped kind's held-out scores, then both kinds'
            "held_out_odd_frames": _rounded(check if tables else check_lr),
            "held_out_odd_frames_tables": _rounded(check),
            "held_out_odd_frames_logistic": _rounded(check_lr),
        }
        out["models"][cs] = entry
        print(
            f"{cs} ({'tables' if tables else 'logistic'}): {len(y)} pixels, accuracy "
            f"{y.mean():.3f}, log loss {loss:.3f}, ECE "
            f"{ece:.3f} ({time.perf_counter() - t0:.0f} s)"
            + "\n  held out (fit on even frames, scored on odd; accuracy / kept 80 % / ECE):"
            + "\n    tables:   "
            + ", ".join(f"{n} {a:.3f} / {k80:.3f} / {e:.3f}" for n, (a, k80, e) in check.items())
            + "\n    logistic: "
            + ", ".join(f"{n} {a:.3f} / {k80:.3f} / {e:.3f}" for n, (a, k80, e) in check_lr.items())
        )
        del x, xx_all
    if args.write:
        MODEL_PATH.write_text(json.dumps(out, indent=None, separators=(",", ":")) + "\n")
        print(f"written {MODEL_PATH}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", type=Path, action="append", help="fit on this campaign")
    parser.add_argument("--score", type=Path, help="score the shipped model on this campaign")
    parser.add_argument("--refiners", default="crf,felzenszwalb,slic,none")
    parser.add_argument("--stride", type=int, default=13)
    parser.add_argument("--cache", type=Path, help="keep and reuse every frame's inputs here")
    parser.add_argument("--every", type=int, default=1, help="--score: every n-th frame only")
    parser.add_argument("--write", action="store_true", help="write autoseg/data/confidence.json")
    parser.add_argument(
        "--plots", type=Path, help="--score: write CM-6 coverage / reliability plots here"
    )
    args = parser.parse_args()
    names = args.refiners.split(",")
    if args.score is not None:
        score(args.score, names, args.cache, args.every, args.plots)
    elif args.campaign:
        fit(args, names)
    else:
        parser.error("give --campaign (fit) or --score (score the shipped model)")


if __name__ == "__main__":
    main()
