"""`autoseg run` from and to real stores (Azurite, moto S3): same outputs as the local run."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from autoseg.storage import Store
from autoseg.storage.campaigns import stage_campaign, streamed
from autoseg.storage.outputs import MANIFEST

pytestmark = pytest.mark.services

ARGS = ["--refiner", "none", "--no-mlflow"]


def upload_folder(folder: Path, url: str) -> Store:
    """Every file of ``folder`` as an object under ``url``."""
    store = Store.at(url)
    for f in sorted(folder.rglob("*")):
        if f.is_file():
            store.upload(f.relative_to(folder).as_posix(), f)
    return store


def images(out: Path) -> dict[str, bytes]:
    """The per-frame image outputs of a run folder, by relative name."""
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for kind in ("labels", "projected", "confidence", "overlays")
        for p in sorted(out.glob(f"*/{kind}/*.png"))
    }


def fetch(store: Store, dest: Path) -> Path:
    """Every object of ``store`` copied under ``dest`` (what a reader of the outputs gets)."""
    for rel in store.list():
        store.download(rel, dest / rel)
    return dest


@pytest.fixture(scope="module")
def local_run(tiny_campaign, tmp_path_factory, prefect_harness):
    """The tiny campaign labelled from and to local folders (the reference)."""
    from autoseg_app.cli import app

    out = tmp_path_factory.mktemp("local") / "out"
    res = CliRunner().invoke(app, ["run", str(tiny_campaign), "--out", str(out), *ARGS])
    assert res.exit_code == 0, res.output
    return out


def test_staging_copies_the_small_files_and_leaves_the_frames(az_env, tiny_campaign, tmp_path):
    az_env.create_container("stage")
    upload_folder(tiny_campaign, "az://stage/campaigns/tiny")
    staged = stage_campaign("az://stage/campaigns/tiny", tmp_path / "cache")
    assert (staged / "campaign.yaml").read_bytes() == (tiny_campaign / "campaign.yaml").read_bytes()
    from autoseg.campaign import load_campaign, manifest_hash

    camp, local = load_campaign(staged), load_campaign(tiny_campaign)
    frames = [f for t in camp.trajectories for f in t.frames]
    assert len(frames) == local.frame_count == 4
    assert all(
        f.url and f.url.startswith("az://stage/campaigns/tiny/trajectories/") for f in frames
    )
    assert all(not f.path.exists() for f in frames)  # streamed when labelled, not staged
    assert all(f.label_url for f in frames) and all(f.label_path for f in frames)
    assert not any(
        streamed(p.relative_to(staged).as_posix()) for p in staged.rglob("*") if p.is_file()
    )
    assert manifest_hash(staged) == manifest_hash(tiny_campaign)  # same fingerprint as local
    store = Store.at("az://stage/campaigns/tiny")
    [traj] = camp.trajectories
    store.write_bytes(f"trajectories/{traj.id}/gimbal.csv", b"t,qw,qx,qy,qz\n")
    stage_campaign(store.loc, tmp_path / "cache")
    assert (staged / "trajectories" / traj.id / "gimbal.csv").is_file()
    store.remove(f"trajectories/{traj.id}/gimbal.csv")  # gone from the store: gone when restaged
    assert stage_campaign(store.loc, tmp_path / "cache") == staged
    assert not (staged / "trajectories" / traj.id / "gimbal.csv").exists()
    assert manifest_hash(staged) == manifest_hash(tiny_campaign)


def test_run_from_azurite_to_azurite_equals_the_local_run(
    az_env, tiny_campaign, local_run, tmp_path, monkeypatch
):
    from autoseg_app.cli import app

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    az_env.create_container("field")
    upload_folder(tiny_campaign, "az://field/campaigns/tiny")
    argv = ["run", "az://field/campaigns/tiny", "--out", "az://field/labels/tiny", *ARGS]
    res = CliRunner().invoke(app, argv)
    assert res.exit_code == 0, res.output
    assert "4 frames: 4 labelled, 0 reused" in res.output
    store = Store.at("az://field/labels/tiny")
    got = fetch(store, tmp_path / "got")
    assert images(got) == images(local_run) and len(images(got)) == 16
    manifest = json.loads((got / MANIFEST).read_text())
    names = {o["name"] for o in manifest["objects"]}
    assert names == set(store.list()) - {MANIFEST}
    assert {"metrics.json", "run.json", "report.html"} <= names
    ours, theirs = (json.loads((d / "metrics.json").read_text()) for d in (got, local_run))
    assert ours["refined"] == theirs["refined"] and ours["projected"] == theirs["projected"]
    assert "AccountKey" not in (got / "run.json").read_text()
    # a rerun whose local staging folder is gone lists the store and reuses every frame
    shutil.rmtree(tmp_path / "home" / "cache" / "stores" / "outputs")
    again = CliRunner().invoke(app, argv)
    assert again.exit_code == 0, again.output
    assert "4 frames: 0 labelled, 4 reused" in again.output
    assert store.exists(MANIFEST)


def test_run_from_s3_to_s3_round_trip(s3_env, tiny_campaign, local_run, tmp_path, monkeypatch):
    from autoseg_app.cli import app

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    s3_env.create_bucket("field")
    upload_folder(tiny_campaign, "s3://field/campaigns/tiny")
    argv = ["run", "s3://field/campaigns/tiny", "--out", "s3://field/labels/tiny", *ARGS]
    res = CliRunner().invoke(app, argv)
    assert res.exit_code == 0, res.output
    got = fetch(Store.at("s3://field/labels/tiny"), tmp_path / "got")
    assert images(got) == images(local_run) and (got / MANIFEST).is_file()


def test_expired_sas_is_one_line_exit_2(azurite, tiny_campaign, tmp_path, monkeypatch):
    import datetime as dt

    from autoseg_app.cli import app

    azurite.create_container("late")
    for k, v in azurite.env.items():
        monkeypatch.setenv(k, v)
    upload_folder(tiny_campaign, "az://late/c")
    env = azurite.sas_env("late", dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5))
    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    res = CliRunner().invoke(
        app, ["run", "az://late/c", "--out", str(tmp_path / "out"), *ARGS], env=env
    )
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: az://late/c: ")
    assert "HTTP 403" in lines[0] and "AZURE_STORAGE_CONNECTION_STRING" in lines[0]
    assert "Traceback" not in res.output and "sig=" not in res.output


def test_validate_a_store_campaign(az_env, tiny_campaign, tmp_path, monkeypatch):
    from autoseg_app.cli import app

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    az_env.create_container("check")
    upload_folder(tiny_campaign, "az://check/c")
    res = CliRunner().invoke(app, ["validate", "az://check/c"])
    assert res.exit_code == 0, res.output
    assert "1 trajectories" in res.output
    missing = CliRunner().invoke(app, ["validate", "az://check/nothing-here"])
    assert missing.exit_code == 2 and "no campaign.yaml under this prefix" in missing.output
