"""A static HTML report of a campaign run: ``OUT/report.html``.

One file that opens from disk in any browser, with no server and no network: inline CSS and a
few lines of inline JavaScript (click a column header to sort the per-trajectory table), images
by path relative to ``OUT`` (or embedded as ``data:`` URIs with ``embed=True``, for a copy that
stands alone, e.g. in MLflow). It shows the campaign's mIoU (dataset and trajectory-averaged,
projected and refined), the per-trajectory table (frames, failures, mIoU, per-class IoU), the
legend and confusion-matrix plots, each trajectory's mIoU-along-the-flight plot and sample strip
(thermal | projected | refined | truth), the failures, and the configuration used (``run.json``).
Everything it shows is read from the files the run wrote (see :mod:`autoseg.layout`); the page is
rendered with Jinja2 from ``autoseg/templates/report.html`` (autoescaped: campaign names, reasons
and configuration values cannot inject markup).
"""

from __future__ import annotations

import base64
import json
import math
from dataclasses import asdict
from datetime import UTC, datetime
from functools import cache
from pathlib import Path
from typing import Any

import jinja2
from markupsafe import Markup

from autoseg.layout import OutputLayout
from autoseg.outputs import atomic_write
from autoseg.result_files import read_metrics, read_run_record, read_trajectory_metrics
from autoseg.results import CampaignMetrics, RunRecord, TrajectorySummary

REPORT_NAME = "report.html"

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:2rem;color:#1b1f24;
  max-width:1400px}
h1{font-size:1.5rem;margin-bottom:.2rem}
h2{font-size:1.2rem;margin-top:2rem;border-bottom:1px solid #d0d7de}
.meta{color:#57606a;font-size:.9rem} .cards{display:flex;gap:1rem;flex-wrap:wrap;margin:1rem 0}
.card{border:1px solid #d0d7de;border-radius:6px;padding:.6rem 1rem;min-width:12rem}
.card b{font-size:1.4rem;display:block}
table{border-collapse:collapse;font-size:.9rem} th,td{border:1px solid #d0d7de;padding:.3rem .6rem}
th{background:#f6f8fa;cursor:pointer;user-select:none;white-space:nowrap}
td.n{text-align:right;font-variant-numeric:tabular-nums}
th[aria-sort=ascending]::after{content:" \\25B2"} th[aria-sort=descending]::after{content:" \\25BC"}
tr.bad td{background:#fff5f5} figure{margin:1rem 0} figcaption{color:#57606a;font-size:.85rem}
img{max-width:100%;border:1px solid #d0d7de}
.plots{display:flex;flex-wrap:wrap;gap:1rem;align-items:flex-start}
.plots figure{flex:1 1 380px} pre{background:#f6f8fa;padding:1rem;overflow:auto;font-size:.8rem}
"""

JS = """
document.querySelectorAll('table.sortable').forEach(function(table){
  var heads = table.tHead.rows[0].cells;
  Array.prototype.forEach.call(heads, function(th, col){
    th.addEventListener('click', function(){
      var asc = th.getAttribute('aria-sort') !== 'ascending';
      Array.prototype.forEach.call(heads, function(h){ h.removeAttribute('aria-sort'); });
      th.setAttribute('aria-sort', asc ? 'ascending' : 'descending');
      var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
      rows.sort(function(a, b){
        var x = a.cells[col].getAttribute('data-v'), y = b.cells[col].getAttribute('data-v');
        var nx = parseFloat(x), ny = parseFloat(y), d;
        if (x === '' && y === '') d = 0; else if (x === '') d = 1; else if (y === '') d = -1;
        else if (!isNaN(nx) && !isNaN(ny)) d = asc ? nx - ny : ny - nx;
        else d = asc ? x.localeCompare(y) : y.localeCompare(x);
        return d;
      });
      rows.forEach(function(r){ body.appendChild(r); });
    });
  });
});
"""


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except ValueError as exc:
        raise ValueError(
            f"{path} is not valid JSON ({exc}); rerun the campaign to rewrite it"
        ) from exc


def _missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and not math.isfinite(value))


def _fmt(value: Any, digits: int = 3) -> str:
    """A value as the report shows it (``–`` when missing, floats to ``digits``)."""
    if _missing(value):
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _raw(value: Any) -> str:
    """A table cell's sort key (``data-v``): the value itself, empty when missing."""
    return "" if _missing(value) else str(value)


@cache
def _environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("autoseg", "templates"),
        autoescape=jinja2.select_autoescape(["html"]),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=False,
    )
    env.globals.update(fmt=_fmt, raw=_raw)
    env.filters["tojson_pretty"] = lambda value: json.dumps(value, indent=2)
    return env


def _figure(out: Path, path: Path, caption: str, embed: bool) -> dict[str, str] | None:
    """``{"src", "caption"}`` of an image the run wrote (None if it does not exist)."""
    if not path.exists():
        return None
    if embed:
        src = "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")
    else:
        src = path.relative_to(out).as_posix()
    return {"src": src, "caption": caption}


def trajectory_rows(out: Path, metrics: CampaignMetrics) -> list[TrajectorySummary]:
    """Per-trajectory summaries: each trajectory's file, updated by ``metrics.json``'s entry."""
    layout = OutputLayout(out)
    listed = metrics.trajectories
    ids = list(listed) or sorted(p.parent.name for p in out.glob("*/metrics.json"))
    rows = []
    for tid in ids:
        own = layout.trajectory_metrics(tid)
        entry = listed.get(tid)
        if own.exists():
            row = read_trajectory_metrics(own)
        elif entry is not None:
            row = TrajectorySummary(
                trajectory=tid, class_set=str(metrics.class_set), frames=entry.frames
            )
        else:
            continue
        if entry is not None:  # the campaign's entry wins where it has a value
            update = {k: v for k, v in entry if v is not None}
            row = row.model_copy(update=update)
        rows.append(row)
    return rows


def render_report(out: str | Path, *, embed: bool = False, title: str | None = None) -> str:
    """The report's HTML for the campaign run in ``out``.

    Args:
        out: output folder of a campaign run (holds ``metrics.json``; ``run.json`` optional).
        embed: embed the images (a standalone file) instead of linking them relative to ``out``.
        title: heading (default: the campaign's name from ``run.json``).

    Raises:
        FileNotFoundError: ``out`` has no ``metrics.json`` (the run did not finish).
    """
    out = Path(out).resolve()
    layout = OutputLayout(out)
    if not layout.metrics.exists():
        raise FileNotFoundError(
            f"{layout.metrics} does not exist: {out} is not the output folder of a finished "
            "campaign "
            "run (autoseg run CAMPAIGN --out OUT writes it)"
        )
    metrics = read_metrics(layout.metrics)  # any schema version up to the current one
    run = read_run_record(layout.run_record) if layout.run_record.exists() else RunRecord()
    config = run.config or {}
    name = title or config.get("name") or out.name
    class_set = metrics.class_set or "?"
    refiner = metrics.refiner or "?"
    rows = trajectory_rows(out, metrics)
    class_names = next(
        (
            list(score.iou)
            for r in rows
            for k in ("refined", "projected")
            if (score := r.score(k)) is not None and score.iou
        ),
        [],
    )

    frames = metrics.frames
    cards: list[tuple[str, Any]] = [
        ("frames labelled", frames.done),
        ("failed", frames.failed),
        ("skipped", frames.skipped),
        ("degraded (unknown ground)", frames.degraded),
    ]
    for kind in ("projected", "refined"):
        dataset = metrics.score(kind)
        if dataset is not None:
            cards.append((f"{kind} mIoU (dataset)", dataset.dataset_miou))
            cards.append((f"{kind} mIoU (trajectory-avg)", dataset.trajectory_averaged_miou))
    conf = metrics.confidence
    if conf is not None:
        cards.append(
            ("kept-pixel accuracy at 80 % coverage", conf.accuracy_at_coverage.get("0.80"))
        )
        cards.append(("confidence calibration error (ECE)", conf.reliability.ece))

    campaign_figures = [_figure(out, layout.legend, f"legend ({class_set})", embed)]
    for kind in ("projected", "refined"):
        campaign_figures.append(
            _figure(out, layout.confusion_plot(kind), f"confusion matrix, {kind} labels", embed)
        )
    if conf is not None:
        campaign_figures.append(
            _figure(
                out,
                layout.coverage_plot,
                "confidence: accuracy of the kept pixels against coverage (most confident first)",
                embed,
            )
        )
        campaign_figures.append(
            _figure(
                out,
                layout.reliability_plot,
                "confidence: reliability diagram (predicted against observed accuracy)",
                embed,
            )
        )

    table = []
    for r in rows:
        tid = r.trajectory
        proj, ref = r.projected, r.refined
        table.append(
            {
                "trajectory": tid,
                "frames": {k: getattr(r.frames, k) for k in ("done", "failed", "skipped")},
                "projected": {"miou": None if proj is None else proj.miou},
                "refined": {"miou": None if ref is None else ref.miou},
                "iou": (ref and ref.iou) or (proj and proj.iou) or {},
                "failures": [f.model_dump() for f in r.failures],
                "degraded": [d.model_dump() for d in r.degraded],
                "per_frame_figure": _figure(
                    out,
                    layout.per_frame_plot(tid),
                    f"{tid}: mIoU per frame along the trajectory",
                    embed,
                ),
                "samples_figure": _figure(
                    out,
                    layout.samples(tid),
                    f"{tid}: sample frames: thermal | projected | refined | ground truth",
                    embed,
                ),
            }
        )
    chosen = run.refiner_choice or metrics.refiner_choice
    choice = asdict(chosen) if chosen else None
    extra = {
        k: value
        for k in ("fingerprint", "terrain", "mlflow_run_id", "mlflow_tracking_uri")
        if (value := getattr(run, k))
    }
    heads = ["trajectory", "frames", "failed", "skipped", "projected mIoU", "refined mIoU"]
    heads += [f"IoU {c}" for c in class_names]
    exports = _read_json(layout.exports_record) if layout.exports_record.exists() else []
    return (
        _environment()
        .get_template("report.html")
        .render(
            css=Markup(CSS),  # trusted constants of this module, not escaped
            js=Markup(JS),
            name=name,
            refiner=str(refiner),
            class_set=str(class_set),
            campaign=str(run.campaign or "?"),
            out=str(out),
            written=datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
            choice={k: str(choice.get(k)) for k in ("requested", "name", "reason")}
            if choice
            else None,
            mlflow=metrics.mlflow,
            cards=cards,
            heads=heads,
            class_names=class_names,
            rows=table,
            campaign_figures=[f for f in campaign_figures if f],
            settings=run.settings.model_dump(mode="json", exclude_unset=True)  # as written
            or {"refiner": refiner, "class_set": class_set},
            config=config,
            extra=extra,
            exports=[
                {
                    "format": str(e.get("format")),
                    "dest": str(e.get("dest")),
                    "href": _export_href(out, Path(str(e.get("dest")))),
                    "written": str(e.get("written", "")),
                }
                for e in exports
            ],
        )
    )


def _export_href(out: Path, dest: Path) -> str:
    """A link to an export folder: relative to ``out`` when it lies inside, else a file URL."""
    try:
        return dest.resolve().relative_to(out).as_posix() + "/"
    except ValueError:
        return dest.resolve().as_uri() + "/"


def write_report(out: str | Path, *, embed: bool = False, path: str | Path | None = None) -> Path:
    """Write the report of the run in ``out`` atomically; returns its path.

    Args:
        out: output folder of a campaign run.
        embed: embed the images (needed when ``path`` lies outside ``out``).
        path: where to write (default ``OUT/report.html``).
    """
    out = Path(out).resolve()
    target = Path(path).resolve() if path else out / REPORT_NAME
    if not embed and target.parent != out:
        raise ValueError(
            f"a report outside {out} cannot link its images; pass embed=True to write {target}"
        )
    text = render_report(out, embed=embed)
    with atomic_write(target, "w") as fh:
        fh.write(text)
    return target
