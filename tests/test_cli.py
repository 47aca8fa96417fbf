import subprocess
import sys

import pytest
from typer.testing import CliRunner

from autoseg_app.cli import _parse_options, app


def _panel_rows(text: str, panel: str) -> list[str]:
    """The first word of each row of a rich help panel (``Commands``, ``Options``)."""
    rows, inside = [], False
    for line in text.splitlines():
        if line.startswith("╭─ "):
            inside = line.startswith(f"╭─ {panel} ")
        elif inside and line.startswith("│ "):
            cell = line[2:].lstrip("* ")  # required rows start with "*"
            if cell and len(line) - len(cell) <= 7:  # a row, not a wrapped description
                rows.append(cell.split()[0])
    return rows


def test_console_entry_point_help():
    import typer

    out = subprocess.run(
        [sys.executable, "-m", "autoseg", "--help"],
        capture_output=True,
        text=True,
        check=True,
        env={**__import__("os").environ, "COLUMNS": "120"},
    )
    commands = _panel_rows(out.stdout, "Commands")
    # whole command names, one row each (a description saying "server" is not `serve`)
    assert commands == list(typer.main.get_command(app).commands)
    assert {"run", "validate", "synth", "demo", "serve", "report", "export"} <= set(commands)


def test_run_help_lists_the_options():
    res = CliRunner().invoke(app, ["run", "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0
    flags = set(_panel_rows(res.output, "Options"))
    assert {
        "--out",
        "--refiner",
        "--class-set",
        "--trajectory",
        "--batch-size",
        "--dask",
        "--option",
        "--ignore-below",
    } <= flags


def test_refiner_choices_come_from_the_registry_and_default_to_auto():
    from autoseg.refine.registry import refiner_choices

    wide = {"COLUMNS": "250"}  # rich wraps the help table to the terminal
    res = CliRunner().invoke(app, ["run", "--help"], env=wide)
    assert "[" + "|".join(refiner_choices()) + "]" in res.output
    assert "[default: auto]" in res.output
    assert "[default: auto]" in CliRunner().invoke(app, ["demo", "--help"], env=wide).output


def test_synth_preset_choices_come_from_the_registry():
    from autoseg.synth import PRESETS

    res = CliRunner().invoke(app, ["synth", "--help"], env={"COLUMNS": "250"})
    assert res.exit_code == 0, res.output
    [row] = [line for line in res.output.splitlines() if "--preset" in line]
    assert "[" + "|".join(PRESETS) + "]" in row and "TEXT" not in row
    for name, p in PRESETS.items():  # each size said once, from the registry
        assert f"{name}: {p.trajectories} x {p.frames} frames, {p.width} x {p.height}" in row
    assert "[default: demo]" in row


def _command_paths(command, path=()):
    yield path
    for name, sub in getattr(command, "commands", {}).items():
        yield from _command_paths(sub, (*path, name))


def test_every_help_shows_click_type_names():
    import re

    import typer

    paths = list(_command_paths(typer.main.get_command(app)))
    assert ("import", "px4") in paths and ("run",) in paths
    for path in paths:
        res = CliRunner().invoke(app, [*path, "--help"], env={"COLUMNS": "250"})
        assert res.exit_code == 0, (path, res.output)
        # typer's own notation: <bool>, <int range>, <list[str]>, <path>, {campaign}
        assert not re.search(r"<[a-z][a-z \[\]|-]*>|\{[a-z_]+\}", res.output), (path, res.output)
    run_help = CliRunner().invoke(app, ["run", "--help"], env={"COLUMNS": "250"}).output
    assert "Usage: root run [OPTIONS] CAMPAIGN" in run_help
    rows = {m[1]: line for line in run_help.splitlines() if (m := re.search(r"(--[a-z-]+)", line))}
    assert " PATH|URL " in rows["--out"] and " TEXT " in rows["--dask"]
    assert "INTEGER [x>=1]" in rows["--batch-size"]
    assert "FLOAT [0.0<=x<=1.0]" in rows["--ignore-below"]
    assert "[cm6|cm5|cm3]" in rows["--class-set"]
    assert " TEXT " in rows["--trajectory"]  # repeatable: the item's type
    assert "BOOL" not in rows["--mlflow"] and "BOOL" not in rows["--verbose"]  # flags: no type
    px4 = CliRunner().invoke(app, ["import", "px4", "--help"], env={"COLUMNS": "250"}).output
    assert "FLOAT" in px4 and "Usage: root import px4 [OPTIONS] LOG" in px4


def test_refiner_options_are_yaml_scalars():
    assert _parse_options(
        ["n_segments=200", "sigma=0.5", "device=cpu", "enforce-connectivity=false"]
    ) == {"n_segments": 200, "sigma": 0.5, "device": "cpu", "enforce_connectivity": False}


@pytest.mark.parametrize("item", ["n_segments", "=200"])
def test_bad_option_is_explained(item, capsys):
    import typer

    with pytest.raises(typer.Exit) as exc:
        _parse_options([item])
    assert exc.value.exit_code == 2
    err = capsys.readouterr().err
    assert err.strip() == f"--option {item!r}: write KEY=VALUE, e.g. --option n_segments=200"


def test_validate_reports_trajectories(tiny_campaign):
    res = CliRunner().invoke(app, ["validate", str(tiny_campaign)])
    assert res.exit_code == 0, res.output
    assert "EPSG:32616" in res.output and "4 frames (4 with ground truth)" in res.output


def test_validate_names_the_broken_pose_row(tiny_campaign, tmp_path):
    import shutil

    campaign = tmp_path / "c"
    shutil.copytree(tiny_campaign, campaign)
    poses = next((campaign / "trajectories").glob("*/poses.csv"))
    lines = poses.read_text().splitlines()
    cells = lines[3].split(",")
    cells[4] = "2.0"  # qw: a quaternion of norm > 1
    lines[3] = ",".join(cells)
    poses.write_text("\n".join(lines) + "\n")
    res = CliRunner().invoke(app, ["validate", str(campaign)])
    assert res.exit_code == 2
    assert f"{poses}:4: quaternion" in res.output and "not 1" in res.output


# -- user errors: one line naming the fix, exit status 2, a traceback only with --debug ----------


def _one_line_error(res) -> str:
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    assert "Traceback" not in res.output
    return lines[0]


@pytest.fixture
def broken_campaign(tiny_campaign, tmp_path):
    import shutil

    campaign = tmp_path / "c"
    shutil.copytree(tiny_campaign, campaign)
    return campaign


def test_validate_opens_local_rasters_missing_elevation(broken_campaign):
    (broken_campaign / "rasters" / "dem_3m.tif").unlink()
    line = _one_line_error(CliRunner().invoke(app, ["validate", str(broken_campaign)]))
    assert "elevation raster" in line and "dem_3m.tif does not exist" in line
    assert "fix sources.elevation.path" in line


def test_validate_rejects_a_raster_without_crs(broken_campaign):
    import numpy as np
    import rasterio

    path = broken_campaign / "rasters" / "dem_3m.tif"
    with rasterio.open(path) as ds:
        data, profile = ds.read(), ds.profile
    profile.pop("crs")
    path.unlink()
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(data.astype(np.float32))
    line = _one_line_error(CliRunner().invoke(app, ["validate", str(broken_campaign)]))
    assert "has no CRS" in line and "gdal_edit.py -a_srs" in line


def test_validate_lists_rasters_and_checks_the_refiner_starts(tiny_campaign):
    res = CliRunner().invoke(app, ["validate", str(tiny_campaign), "--refiner", "slic"])
    assert res.exit_code == 0, res.output
    assert "elevation: " in res.output and "EPSG:5070" in res.output
    assert "refiner slic starts" in res.output


def test_validate_refiner_sam_without_checkpoint(tiny_campaign, monkeypatch, tmp_path):
    monkeypatch.delenv("AUTOSEG_SAM_CHECKPOINT", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.cache/autoseg/sam/ checkpoint
    line = _one_line_error(
        CliRunner().invoke(app, ["validate", str(tiny_campaign), "--refiner", "sam"])
    )
    assert (
        "SAM checkpoint" in line and "does not exist" in line and "AUTOSEG_SAM_CHECKPOINT" in line
    )


@pytest.mark.services  # the run starts Prefect's embedded server
def test_run_sam_without_checkpoint_fails_once_before_any_frame(
    tiny_campaign, monkeypatch, tmp_path
):
    monkeypatch.delenv("AUTOSEG_SAM_CHECKPOINT", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    out = tmp_path / "out"
    res = CliRunner().invoke(
        app, ["run", str(tiny_campaign), "-o", str(out), "--refiner", "sam", "--no-mlflow"]
    )
    line = _one_line_error(res)
    assert "SAM checkpoint" in line
    assert not list(out.rglob("*.png"))  # nothing was labelled


@pytest.mark.services  # the run starts Prefect's embedded server
def test_run_with_a_missing_raster_fails_at_once(broken_campaign, tmp_path):
    import time

    (broken_campaign / "rasters" / "dem_3m.tif").unlink()
    t0 = time.monotonic()
    res = CliRunner().invoke(
        app, ["run", str(broken_campaign), "-o", str(tmp_path / "out"), "--no-mlflow"]
    )
    line = _one_line_error(res)
    assert "dem_3m.tif does not exist" in line
    assert time.monotonic() - t0 < 10  # no retries (they took 58 s)


def test_synth_unknown_preset_names_the_presets(tmp_path):
    """A choice outside the registry is refused as every choice option's (--refiner too)."""
    from autoseg.synth import PRESETS

    res = CliRunner().invoke(
        app, ["synth", str(tmp_path / "x"), "--preset", "huge"], env={"COLUMNS": "250"}
    )
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert "Invalid value for '--preset'" in res.output
    assert "'huge' is not one of " + ", ".join(map(repr, PRESETS)) in res.output
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["synth", "X", "--preset", "huge"], "Invalid value for '--preset': 'huge' is not one of "),
        (["run", "--bogus"], "No such option: --bogus"),
        (["run"], "Missing argument 'campaign'."),
    ],
)
def test_usage_errors_of_the_console_script_are_one_line(tmp_path, argv, message):
    """The console script turns click's usage box into one line naming the fix (exit 2)."""
    import subprocess
    import sys

    argv = [str(tmp_path / "x") if a == "X" else a for a in argv]
    done = subprocess.run(
        [sys.executable, "-m", "autoseg", *argv], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2, done.stderr
    assert done.stdout == ""
    (line,) = done.stderr.splitlines()
    assert line.startswith("error: " + message), line
    assert line.endswith(f"(see `python -m autoseg {argv[0]} --help`)"), line
    assert not (tmp_path / "x").exists()


def test_report_without_metrics_is_one_line(tmp_path):
    _one_line_error(CliRunner().invoke(app, ["report", str(tmp_path)]))


def test_debug_shows_the_traceback(tmp_path):
    res = CliRunner().invoke(app, ["report", str(tmp_path)])  # one line without --debug
    assert res.exit_code == 2 and "metrics.json does not exist" in res.output
    res = CliRunner().invoke(app, ["--debug", "report", str(tmp_path)])
    assert isinstance(res.exception, FileNotFoundError)  # raised, so the traceback prints
    res = subprocess.run(
        [sys.executable, "-m", "autoseg", "--debug", "report", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 1, res.stderr
    assert "Traceback" in res.stderr and "FileNotFoundError" in res.stderr


def test_progress_bar_shows_the_stage():
    import io

    from tqdm import tqdm

    from autoseg_tasks.runtime import Progress

    buf = io.StringIO()
    bar = tqdm(total=4, file=buf, desc="c")
    Progress.install(bar)
    try:
        Progress.stage("preparing terrain")
        assert "preparing terrain" in buf.getvalue() and bar.n == 0
        Progress.advance(1, "t01/f0001 done")
        assert bar.n == 1
    finally:
        Progress.install(None)
        bar.close()


def _crop_dem_at(campaign, fraction_of_poses: float) -> None:
    """Rewrite the campaign's DEM keeping only the columns west of a pose quantile."""
    import numpy as np
    import rasterio
    from pyproj import Transformer
    from rasterio.windows import Window
    from rasterio.windows import transform as window_transform

    from autoseg.campaign import load_campaign

    path = campaign / "rasters" / "dem_3m.tif"
    poses = load_campaign(campaign).trajectories[0].poses
    with rasterio.open(path) as ds:
        x, _ = Transformer.from_crs("EPSG:4326", ds.crs, always_xy=True).transform(
            poses.lon, poses.lat
        )
        cut = np.quantile(x, fraction_of_poses) if fraction_of_poses > 0 else x.min() - 50.0
        cols = int((cut - ds.bounds.left) / ds.res[0])
        window = Window(0, 0, cols, ds.height)
        data, profile = ds.read(window=window), ds.profile
        profile.update(width=cols, transform=window_transform(window, ds.transform))
    path.unlink()
    with rasterio.open(path, "w", **profile) as out:
        out.write(data)


def test_validate_reports_pose_coverage_of_each_raster(broken_campaign):
    _crop_dem_at(broken_campaign, 0.5)
    args = ["validate", str(broken_campaign), "--allow-partial-coverage"]  # < 90 %: a warning
    res = CliRunner().invoke(app, args, terminal_width=250)
    assert res.exit_code == 0, res.output
    assert "warning: elevation raster" in res.output
    [line] = [line for line in res.output.splitlines() if line.strip().startswith("elevation:")]
    share = int(line.rsplit("t01_along_river ", 1)[1].split("%")[0])
    assert 35 <= share <= 65  # about the half west of the median pose
    [lc] = [line for line in res.output.splitlines() if line.strip().startswith("landcover:")]
    assert lc.endswith("t01_along_river 100% of footprint)")


def test_validate_rejects_a_raster_under_none_of_a_trajectory(broken_campaign):
    _crop_dem_at(broken_campaign, 0.0)  # ends 50 m west of the westernmost pose
    line = _one_line_error(CliRunner().invoke(app, ["validate", str(broken_campaign)]))
    assert line.startswith("error: elevation raster") and "t01_along_river" in line


def test_partial_writes_reach_the_stream_as_whole_lines_with_the_bar_redrawn():
    import io

    from tqdm import tqdm

    from autoseg_app.cli import _AboveTheBar

    screen, log = io.StringIO(), io.StringIO()
    bar = tqdm(total=4, file=screen, desc="c")
    writer = _AboveTheBar(bar, log)
    writer.write("2026/12/15 INFO mlflow: Creating ")
    assert log.getvalue() == ""  # an unfinished line waits
    writer.write("tables\nWARNING tail")
    assert log.getvalue() == "2026/12/15 INFO mlflow: Creating tables\n"
    writer.close_line()
    assert log.getvalue().splitlines()[1] == "WARNING tail"
    assert screen.getvalue().count("0/4") >= 3  # drawn, then redrawn after each write
    bar.close()


_PROBE = """
import logging, sys
import autoseg_tasks.runtime as rt
from autoseg_app.cli import main

stage = rt.Progress.stage
def probed(cls, text):
    stage(text)
    logging.getLogger("autoseg.probe").warning("probe warning at %s", text)
rt.Progress.stage = classmethod(probed)
sys.argv = ["autoseg", *sys.argv[1:]]
main()
"""


@pytest.mark.services  # a real run: Prefect's embedded server, MLflow
def test_log_lines_of_a_run_are_whole_above_the_bar(tiny_campaign, tmp_path):
    """A real run: MLflow's INFO (a fresh store) and autoseg warnings never share the bar's line."""
    import os
    import re

    env = {**os.environ, "AUTOSEG_HOME": str(tmp_path / "home"), "COLUMNS": "100"}
    cmd = [sys.executable, "-c", _PROBE, "run", str(tiny_campaign), "-o", str(tmp_path / "o")]
    res = subprocess.run(
        [*cmd, "--refiner", "none"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        timeout=300,
    )
    assert res.returncode == 0, res.stdout[-3000:]
    shown = [line.rsplit("\r", 1)[-1] for line in res.stdout.split("\n")]  # what a terminal shows
    probes = [line for line in shown if "probe warning" in line]
    prefect_format = re.compile(
        r"\d\d:\d\d:\d\d\.\d{3} \| WARNING \| autoseg\.probe - probe warning at "
    )
    assert len(probes) >= 3 and all(prefect_format.match(line) for line in probes), probes
    mlflow = [line for line in shown if "INFO mlflow" in line]
    assert mlflow and all(re.match(r"\d{4}/\d\d/\d\d \d\d:\d\d:\d\d INFO", x) for x in mlflow)
    assert "4 frames: 4 labelled" in res.stdout
