"""A store campaign on a real Dask cluster: worker processes read frames from and write to Azurite."""

from __future__ import annotations

import json

import pytest

from autoseg.storage import Store
from autoseg.storage.outputs import MANIFEST

pytestmark = [pytest.mark.services, pytest.mark.slow]


def test_store_campaign_on_a_dask_cluster(
    az_env, prefect_harness, tiny_campaign, tmp_path, monkeypatch
):
    from distributed import LocalCluster

    from autoseg_flows.campaign import campaign_flow

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    az_env.create_container("dask")
    src = Store.at("az://dask/campaigns/tiny")
    for f in sorted(tiny_campaign.rglob("*")):
        if f.is_file():
            src.upload(f.relative_to(tiny_campaign).as_posix(), f)
    with LocalCluster(  # worker processes inherit this environment: the connection string
        n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None
    ) as cluster:
        result = campaign_flow(
            "az://dask/campaigns/tiny",
            "az://dask/labels/tiny",
            refiner="none",
            class_set="cm5",
            batch_size=2,
            track=False,
            dask_address=cluster.scheduler_address,
        )
    assert result["frames"]["done"] == 4
    out = Store.at("az://dask/labels/tiny")
    objects = out.list()
    assert sum("/records/" in k for k in objects) == 4
    manifest = json.loads(out.read_bytes(MANIFEST))
    assert {o["name"] for o in manifest["objects"]} == set(objects) - {MANIFEST}
