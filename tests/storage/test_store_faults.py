"""Faults of a store mid-run: Azurite down for 20 s while a campaign is labelled (slow)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autoseg.storage import Store
from autoseg.storage.outputs import MANIFEST

pytestmark = pytest.mark.services


def _upload(folder: Path, store: Store) -> None:
    for f in sorted(folder.rglob("*")):
        if f.is_file():
            store.upload(f.relative_to(folder).as_posix(), f)


@pytest.mark.slow
def test_azurite_down_20_s_mid_campaign_the_run_retries_and_completes(
    azurite, prefect_harness, tiny_campaign, tmp_path
):
    from prefect.settings import PREFECT_API_URL

    azurite.create_container("outage")
    env = {**os.environ, **azurite.env}
    os.environ.update(azurite.env)  # this process reads the store too
    _upload(tiny_campaign, Store.at("az://outage/campaigns/tiny"))
    out = Store.at("az://outage/labels/tiny")
    env.update(PREFECT_API_URL=PREFECT_API_URL.value(), AUTOSEG_HOME=str(tmp_path / "home"))
    argv = ["run", "az://outage/campaigns/tiny", "--out", out.loc.url, "--refiner", "none"]
    log = tmp_path / "run.log"
    with log.open("w") as fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "autoseg", *argv, "--no-mlflow", "--batch-size", "1"],
            stdout=fh,
            stderr=subprocess.STDOUT,
            env=env,
        )
    try:
        deadline = time.monotonic() + 300
        while not any("/records/" in k for k in out.list()):  # the first frame finished
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.2)
        azurite.stop()
        down_at = time.monotonic()
        time.sleep(20)
        assert proc.poll() is None, log.read_text()  # still retrying, not failed
        azurite.start()
        rc = proc.wait(300)
    finally:
        if proc.poll() is None:
            proc.kill()
        if azurite.proc is None:
            azurite.start()
    text = log.read_text()
    assert rc == 0, text
    assert "4 frames: 4 labelled, 0 reused, 0 failed" in text, text
    assert time.monotonic() - down_at >= 20
    objects = out.list()
    manifest = json.loads(out.read_bytes(MANIFEST))
    assert {o["name"] for o in manifest["objects"]} == set(objects) - {MANIFEST}
    for kind in ("labels", "projected", "confidence", "overlays", "records"):
        ext = ".json" if kind == "records" else ".png"
        assert sum(f"/{kind}/" in k and k.endswith(ext) for k in objects) == 4, kind
    assert "retry" in text  # the store layer said it was retrying
