"""Issue 12, items 2 and 10: thin rasters refused (or flagged), degraded frames, a full ``--out``."""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import rasterio
from typer.testing import CliRunner

from autoseg.campaign import load_campaign
from autoseg.preflight import check_local_rasters
from autoseg.result_files import read_run_record
from autoseg.results import RUN_SCHEMA_VERSION
from autoseg.sources.local import RasterReadError
from autoseg_app.cli import app


def _edit(path: Path, change) -> None:
    """Rewrite a raster's bands with ``change(data, ds)``."""
    with rasterio.open(path) as ds:
        data, profile = ds.read(), ds.profile
        change(data, ds)
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(data)


def _pose_rc(ds, camp) -> tuple[int, int]:
    from pyproj import Transformer

    p = camp.trajectories[0].poses
    x, y = Transformer.from_crs("EPSG:4326", ds.crs, always_xy=True).transform(
        float(np.mean(p.lon)), float(np.mean(p.lat))
    )
    return ds.index(x, y)


@pytest.fixture
def campaign(tiny_campaign, tmp_path):
    c = tmp_path / "c"
    shutil.copytree(tiny_campaign, c)
    return c


def _dem_hole(campaign: Path, radius_m: float = 300.0) -> None:
    """The DEM's nodata (-9999) in a square of half-side ``radius_m`` under the flight."""
    camp = load_campaign(campaign)

    def change(data, ds):
        r, c = _pose_rc(ds, camp)
        k = int(radius_m / abs(ds.transform.a))
        data[:, max(r - k, 0) : r + k, max(c - k, 0) : c + k] = ds.nodata

    _edit(campaign / "rasters/dem_3m.tif", change)


def _half_land_cover(campaign: Path) -> None:
    """Land cover nodata (255) west of the flight: it covers half the site."""
    camp = load_campaign(campaign)

    def change(data, ds):
        _, c = _pose_rc(ds, camp)
        data[:, :, :c] = 255

    _edit(campaign / "rasters/landcover_dw_10m.tif", change)


def test_full_rasters_cover_the_whole_footprint(tiny_campaign):
    infos = {r.kind: r for r in check_local_rasters(load_campaign(tiny_campaign))}
    assert infos["landcover"].coverage == {"t01_along_river": 1.0}
    assert infos["elevation"].coverage == {"t01_along_river": 1.0}


def test_dem_nodata_under_the_flight_is_refused_naming_layer_and_coverage(campaign):
    _dem_hole(campaign)
    with pytest.raises(RasterReadError) as err:
        check_local_rasters(load_campaign(campaign))
    msg = str(err.value)
    assert msg.startswith("elevation raster ") and "\n" not in msg
    share = float(msg.split("only t01_along_river ")[1].split("%")[0])
    assert 55.0 < share < 75.0  # 9 of 25 footprint points in the 300 m hole: 64 %
    res = CliRunner().invoke(app, ["validate", str(campaign)])
    assert (
        res.exit_code == 2 and "elevation raster" in res.output and "--allow-partial" in res.output
    )
    warnings: list[str] = []
    infos = check_local_rasters(
        load_campaign(campaign), allow_partial_coverage=True, warnings=warnings
    )
    assert len(warnings) == 1 and warnings[0].startswith("elevation raster")
    assert 0.55 < next(r for r in infos if r.kind == "elevation").coverage["t01_along_river"] < 0.75


def test_land_cover_over_half_the_site_is_refused_and_the_threshold_is_configurable(campaign):
    _half_land_cover(campaign)
    res = CliRunner().invoke(app, ["validate", str(campaign)])
    assert res.exit_code == 2
    assert "landcover raster" in res.output and "quality.min_coverage is 90%" in res.output
    share = float(res.output.split("only t01_along_river ")[1].split("%")[0])
    assert 35.0 < share < 65.0
    res = CliRunner().invoke(app, ["validate", str(campaign), "--allow-partial-coverage"])
    assert res.exit_code == 0 and "warning: landcover raster" in res.output
    yaml_path = campaign / "campaign.yaml"
    yaml_path.write_text(yaml_path.read_text() + "quality:\n  min_coverage: 0.3\n")
    res = CliRunner().invoke(app, ["validate", str(campaign)])
    assert res.exit_code == 0 and "warning" not in res.output


@pytest.mark.services  # a real run: Prefect's embedded server
def test_with_the_flag_the_run_records_the_warning_and_lists_degraded_frames(
    campaign, tmp_path, monkeypatch
):
    monkeypatch.setenv("HOME", str(tmp_path))
    _dem_hole(campaign, radius_m=450.0)  # most of the view; footprint points at +-500 m valid
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["run", str(campaign), "-o", str(out), "--no-mlflow"])
    assert res.exit_code == 2 and not (out / "metrics.json").exists()
    res = CliRunner().invoke(
        app, ["run", str(campaign), "-o", str(out), "--no-mlflow", "--allow-partial-coverage"]
    )
    assert res.exit_code == 0, res.output
    metrics = json.loads((out / "metrics.json").read_text())
    degraded = metrics["degraded"]["t01_along_river"]
    assert metrics["frames"]["degraded"] == len(degraded) == 4
    assert all(d["unknown_fraction"] > 0.3 for d in degraded)
    print(  # the figures of docs/reliability.md (pytest -s)
        f"\nFIGURES degraded: {len(degraded)}/4 frames, unknown "
        f"{[d['unknown_fraction'] for d in degraded]}, refined mIoU "
        f"{metrics.get('refined', {}).get('dataset_miou')}"
    )
    for d in degraded:  # the per-frame record carries the same fraction
        record = json.loads((out / "t01_along_river/records" / f"{d['frame']}.json").read_text())
        assert record["unknown_fraction"] == pytest.approx(d["unknown_fraction"], abs=1e-4)
    run = read_run_record(out / "run.json")  # written through the typed model
    assert run.schema_version == RUN_SCHEMA_VERSION and run.settings.class_set == "cm6"
    assert run.coverage_warnings[0].startswith("elevation raster")
    assert "4 degraded" in res.output
    assert "degraded frame(s)" in (out / "report.html").read_text()


@pytest.mark.services  # a real run: Prefect's embedded server
def test_intact_rasters_leave_no_frame_degraded(tiny_campaign, tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["run", str(tiny_campaign), "-o", str(out), "--no-mlflow"])
    assert res.exit_code == 0, res.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["frames"]["degraded"] == 0 and metrics["degraded"] == {}
    fractions = [
        json.loads(r.read_text())["unknown_fraction"]
        for r in (out / "t01_along_river/records").glob("*.json")
    ]
    print(f"\nFIGURES intact: unknown {sorted(fractions)}, refined mIoU "
          f"{metrics['refined']['dataset_miou']}")  # fmt: skip
    for rec in (out / "t01_along_river/records").glob("*.json"):
        assert json.loads(rec.read_text())["unknown_fraction"] < 0.3


def _tmpfs(size: str) -> Path:
    d = Path(tempfile.mkdtemp(prefix="autoseg-full-"))
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)], check=False)
    if r.returncode != 0:
        d.rmdir()
        pytest.skip("cannot mount a tmpfs here (not root?): the disk-full test needs one")
    return d


def _autoseg(*args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "autoseg", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)


@pytest.mark.services  # a real run: Prefect's embedded server (and a tmpfs mount)
def test_a_full_output_folder_stops_with_one_error_and_keeps_finished_frames(
    tiny_campaign, tmp_path
):
    """Issue 12 item 10: a real full filesystem (a small tmpfs), filled while the run writes."""
    ref = tmp_path / "ref"
    res = _autoseg("run", str(tiny_campaign), "-o", str(ref), "--no-mlflow")
    assert res.returncode == 0, res.stderr
    stems = sorted(p.stem for p in (ref / "t01_along_river/records").glob("*.json"))
    per_frame = [  # in 4 kB pages, as tmpfs counts them
        sum(-(-p.stat().st_size // 4096) * 4096 for p in ref.rglob(f"{s}*") if p.is_file())
        for s in stems
    ]
    mount = _tmpfs("1m")
    try:
        out = mount / "out"
        out.mkdir()
        room = int(2.5 * max(per_frame))  # room for 2 of the 4 frames, and the lock
        st = os.statvfs(mount)
        (mount / "filler").write_bytes(b"\0" * (st.f_bavail * st.f_frsize - room))
        res = _autoseg(
            "run", str(tiny_campaign), "-o", str(out), "--no-mlflow", "--batch-size", "1",
            "--workers", "1",
        )  # fmt: skip
        assert res.returncode == 2, res.stderr
        text = res.stdout + res.stderr
        lines = [ln for ln in text.splitlines() if "full" in ln or "rror" in ln]
        assert len(lines) == 1, text
        line = lines[0].split("\r")[-1]
        assert line.startswith(f"error: the output folder {out} is full"), line
        needed = float(line.split("about ")[1].split(" MB")[0])
        assert line.count(" frames left") == 1 and "2 finished frames are kept" in line
        assert 0.5 * 2 * min(per_frame) / 1e6 <= needed <= 2 * 2 * max(per_frame) / 1e6
        print(f"\nFIGURES disk full: {line}; per-frame bytes (4 kB pages) {per_frame}")
        assert "Traceback" not in text and str(tiny_campaign) not in text  # no input blamed
        finished = sorted(p.stem for p in (out / "t01_along_river/records").glob("*.json"))
        assert finished == stems[:2]
        for stem in finished:  # each finished frame complete, byte-identical to the reference
            for p in (ref / "t01_along_river").rglob(f"{stem}.png"):
                assert (out / p.relative_to(ref)).read_bytes() == p.read_bytes()
        assert not [p for p in out.rglob("*") if stems[2] in p.name or p.suffix == ".tmp"]
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["finished"] == {"t01_along_river": finished}
        assert "is full" in metrics["stopped"]
        assert metrics["frames"]["done"] == 2 and metrics["frames"]["failed"] == 0
        (mount / "filler").unlink()  # room again: the rerun reuses the finished frames
        res = _autoseg("run", str(tiny_campaign), "-o", str(out), "--no-mlflow")
        assert res.returncode == 0, res.stderr
        assert "2 labelled, 2 reused, 0 failed" in res.stdout
    finally:
        subprocess.run(["umount", str(mount)], check=False)
        mount.rmdir()
