"""The export registry and `autoseg export` (the thin CLI over it)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from autoseg.cli import app
from autoseg.exports import FORMATS, ExportError, exporter, read_run


def test_every_format_has_an_exporter():
    for fmt in FORMATS:
        assert callable(exporter(fmt))
    with pytest.raises(ExportError, match="unknown export format 'yolo'"):
        exporter("yolo")


def test_read_run_lists_frames_and_thermal(tiny_run):
    out, written = tiny_run
    run = read_run(out)
    assert run.scheme.name == "cm6"
    assert [f.key for f in run.frames] == sorted(written)
    assert all(f.thermal is not None and f.thermal.is_file() for f in run.frames)
    assert [f.index for f in run.frames] == [0, 1, 2, 3]


def test_read_run_says_what_is_wrong(tmp_path):
    with pytest.raises(ExportError, match="no run.json"):
        read_run(tmp_path)
    (tmp_path / "run.json").write_text(json.dumps({"settings": {"class_set": "cm3"}}))
    with pytest.raises(ExportError, match="no label images"):
        read_run(tmp_path)


def test_cli_export_writes_and_errors_in_one_line(tiny_run, tmp_path):
    out, _ = tiny_run
    runner = CliRunner()
    dest = tmp_path / "m"
    res = runner.invoke(app, ["export", str(out), "--format", "manifest", "--dest", str(dest)])
    assert res.exit_code == 0, res.output
    assert "manifest export written to" in res.output
    assert len(json.loads((dest / "manifest.json").read_text())["frames"]) == 4
    res = runner.invoke(app, ["export", str(out), "-f", "manifest", "-d", str(dest)])
    assert res.exit_code == 2
    assert "already exists; remove it or choose another --dest" in res.output
    res = runner.invoke(
        app, ["export", str(out), "-f", "coco", "-d", str(tmp_path / "c"), "--ratios", "1,0,0"]
    )
    assert res.exit_code == 2 and "has no option ['ratios']" in res.output
