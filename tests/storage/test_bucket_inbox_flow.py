"""The inbox flow on a bucket prefix against a real Prefect API and Azurite: one run per version."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from autoseg.storage import Store

pytestmark = pytest.mark.services


@pytest.fixture(scope="module")
def campaign_deployment(prefect_harness):
    """A `label-campaign/campaign` deployment (no worker: runs stay scheduled)."""
    from prefect.client.orchestration import get_client

    with get_client(sync_client=True) as client:
        flow_id = client.create_flow_from_name("label-campaign")
        return client.create_deployment(flow_id, name="campaign")


def _runs(deployment_id) -> list:
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import DeploymentFilter, DeploymentFilterId

    with get_client(sync_client=True) as client:
        return client.read_flow_runs(
            deployment_filter=DeploymentFilter(id=DeploymentFilterId(any_=[deployment_id]))
        )


def test_inbox_flow_on_a_bucket_submits_a_finished_upload_once(
    az_env, campaign_deployment, tiny_campaign, tmp_path, monkeypatch
):
    from autoseg_flows.inbox import inbox_flow

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    monkeypatch.delenv("AUTOSEG_CACHE_DIR", raising=False)
    az_env.create_container("binbox")
    site = Store.at("az://binbox/in/site-a")
    files = [(f.relative_to(tiny_campaign).as_posix(), f) for f in sorted(tiny_campaign.rglob("*"))]
    files = [(r, f) for r, f in files if f.is_file()]
    late = [(r, f) for r, f in files if "/frames/" in r][-1:]
    for rel, f in files:
        if (rel, f) not in late:
            site.upload(rel, f)

    def scan() -> dict:
        return inbox_flow("az://binbox/in", "az://binbox/labels", refiner="none", class_set="cm5")

    assert scan()["waiting"] == ["site-a"]  # one listed frame is not uploaded yet
    for rel, f in late:
        site.upload(rel, f)
    assert scan()["waiting"] == ["site-a"]  # complete: one more scan to stay unchanged
    third = scan()
    assert list(third["submitted"]) == ["site-a"]
    assert scan()["known"] == ["site-a"] and scan()["submitted"] == {}
    # this bucket's runs (the session's Prefect API also holds other tests' runs of the deployment)
    [run] = [
        r
        for r in _runs(campaign_deployment)
        if str(r.parameters.get("campaign", "")).startswith("az://binbox/")
    ]
    assert run.parameters["campaign"] == "az://binbox/in/site-a"
    assert run.parameters["out"].startswith("az://binbox/labels/site-a/")
    [ledger] = Path(tmp_path / "home").rglob("ledger.json")  # kept locally, under the cache
    recorded = json.dumps(run.parameters) + ledger.read_text()
    assert "AccountKey" not in recorded and "devstoreaccount1" not in recorded
