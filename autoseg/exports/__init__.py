"""Labels out in the formats training code and annotation tools read (``autoseg export``).

One module per format, each a pure function ``export_<format>(out_dir, dest, **options)`` that
reads the output folder of ``autoseg run`` and writes ``dest`` atomically (a temporary folder
beside it, renamed when complete): ``coco``, ``cityscapes``, ``manifest`` (train / val / test
split by trajectory), ``geojson`` (frame footprints and flight paths) and ``label-studio``
(tasks with brush pre-annotations; :func:`autoseg.exports.labelstudio.import_label_studio`
brings corrected annotations back as ground truth). See docs/exports.md.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from pathlib import Path
from typing import Any

from autoseg.exports._run import ExportError, ExportFrame, RunOutputs, atomic_dir, read_run

#: format name -> "module:function"
FORMATS: dict[str, str] = {
    "coco": "autoseg.exports.coco:export_coco",
    "cityscapes": "autoseg.exports.cityscapes:export_cityscapes",
    "manifest": "autoseg.exports.manifest:export_manifest",
    "geojson": "autoseg.exports.geojson:export_geojson",
    "label-studio": "autoseg.exports.labelstudio:export_label_studio",
}


def exporter(fmt: str) -> Callable[..., Path]:
    """The export function of format ``fmt``."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format {fmt!r}; formats: {sorted(FORMATS)}")
    module, name = FORMATS[fmt].split(":")
    return getattr(import_module(module), name)


def export(fmt: str, out_dir: str | Path, dest: str | Path, **options: Any) -> Path:
    """Export the run in ``out_dir`` as ``fmt`` into ``dest``; ``options`` go to the exporter."""
    import inspect

    fn = exporter(fmt)
    accepted = set(inspect.signature(fn).parameters)
    unknown = sorted(set(options) - accepted)
    if unknown:
        known = sorted(accepted - {"out_dir", "dest", "run"})
        raise ExportError(f"format {fmt!r} has no option {unknown}; its options: {known}")
    path = fn(out_dir, dest, **options)
    record_export(out_dir, fmt, path)
    return path


def record_export(out_dir: str | Path, fmt: str, dest: str | Path) -> None:
    """Add an export to ``OUT/exports.json`` (one entry per destination, the newest kept).

    ``OUT/report.html`` is rewritten when the run has one, so the report links the exports.
    """
    import json
    from datetime import UTC, datetime

    from autoseg.layout import OutputLayout
    from autoseg.outputs import atomic_write

    layout = OutputLayout(Path(out_dir))
    record = layout.exports_record
    entries = json.loads(record.read_text()) if record.exists() else []
    dest = str(Path(dest).resolve())
    entries = [e for e in entries if e.get("dest") != dest]
    entries.append(
        {
            "format": fmt,
            "dest": dest,
            "written": datetime.now(UTC).isoformat(timespec="seconds"),
        }
    )
    with atomic_write(record, "w") as fh:
        fh.write(json.dumps(entries, indent=2))
    if (layout.root / "report.html").exists():
        from autoseg.report import write_report

        write_report(layout.root)


__all__ = [
    "FORMATS",
    "ExportError",
    "ExportFrame",
    "RunOutputs",
    "atomic_dir",
    "export",
    "exporter",
    "read_run",
    "record_export",
]
