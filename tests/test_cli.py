import subprocess
import sys

import pytest
from typer.testing import CliRunner

from autoseg.cli import _parse_options, app


def test_console_entry_point_help():
    out = subprocess.run(
        [sys.executable, "-m", "autoseg", "--help"], capture_output=True, text=True, check=True
    )
    for command in ("run", "validate", "synth", "demo", "serve"):
        assert command in out.stdout


def test_run_help_lists_the_options():
    res = CliRunner().invoke(app, ["run", "--help"], terminal_width=200)
    assert res.exit_code == 0
    for flag in (
        "--out",
        "--refiner",
        "--class-set",
        "--trajectory",
        "--batch-size",
        "--dask",
        "--option",
    ):
        assert flag in res.output


def test_refiner_choices_come_from_the_registry_and_default_to_auto():
    from autoseg.refine.registry import refiner_choices

    wide = {"COLUMNS": "250"}  # rich wraps the help table to the terminal
    res = CliRunner().invoke(app, ["run", "--help"], env=wide)
    assert "<" + "|".join(refiner_choices()) + ">" in res.output
    assert "[default: auto]" in res.output
    assert "[default: auto]" in CliRunner().invoke(app, ["demo", "--help"], env=wide).output


def test_refiner_options_are_yaml_scalars():
    assert _parse_options(
        ["n_segments=200", "sigma=0.5", "device=cpu", "enforce-connectivity=false"]
    ) == {"n_segments": 200, "sigma": 0.5, "device": "cpu", "enforce_connectivity": False}


def test_bad_option_is_explained():
    import typer

    with pytest.raises(typer.Exit):
        _parse_options(["n_segments"])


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
