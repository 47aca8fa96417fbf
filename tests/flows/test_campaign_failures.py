"""Failures of the campaign flow: retries only for what can heal, no MLflow run left RUNNING,
parameter bounds enforced by the Prefect server for deployment runs (Run form, REST API)."""

from __future__ import annotations

import shutil
import time

import pytest
from prefect import flow
from prefect.states import Failed

from autoseg.config import CampaignError
from autoseg.sources.local import RasterReadError
from autoseg.sources.retry import NoCoverageError, TransientAcquisitionError
from autoseg_tasks.terrain import prepare_terrain_task, retry_if_transient


@pytest.mark.parametrize(
    ("exc", "retry"),
    [
        (TransientAcquisitionError("503 after 5 attempts"), True),
        (ConnectionError("connection reset by peer"), True),
        (RasterReadError("raster x.tif does not exist"), False),
        (CampaignError("campaign.yaml:3: bad"), False),
        (NoCoverageError("no items over the area"), False),
        (KeyError("a bug"), False),
    ],
)
def test_terrain_retries_only_transient_failures(exc, retry):
    assert retry_if_transient(None, None, Failed(data=exc)) is retry


@pytest.fixture
def campaign_copy(tiny_campaign, tmp_path):
    campaign = tmp_path / "campaign"
    shutil.copytree(tiny_campaign, campaign)
    return campaign


@pytest.mark.slow
def test_missing_raster_fails_terrain_once(prefect_harness, campaign_copy):
    (campaign_copy / "rasters" / "dem_3m.tif").unlink()

    @flow
    def just_terrain():
        return prepare_terrain_task(str(campaign_copy))

    t0 = time.monotonic()
    state = just_terrain(return_state=True)
    elapsed = time.monotonic() - t0
    assert state.is_failed()
    with pytest.raises(RasterReadError, match="dem_3m.tif does not exist"):
        state.result()
    assert elapsed < 5.0  # one attempt: a retry would wait 5 s first (the old task took ~35 s)


@pytest.mark.slow
def test_no_mlflow_run_left_running_when_the_flow_fails(
    prefect_harness, tiny_campaign, tmp_path, monkeypatch
):
    """A failure while the trajectory run logs its artifacts: both runs end FAILED."""
    from mlflow.tracking import MlflowClient

    from autoseg_flows.campaign import campaign_flow
    from autoseg_tasks import tracking

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)

    def disk_full(*args, **kwargs):  # fault injection: the artifact store fails mid-run
        raise OSError("No space left on device")

    monkeypatch.setattr(tracking, "log_artifacts", disk_full)
    state = campaign_flow(
        str(tiny_campaign),
        str(tmp_path / "out"),
        refiner="none",
        experiment="failing",
        return_state=True,
    )
    assert state.is_failed()
    c = MlflowClient(tracking_uri=uri)
    exp = c.get_experiment_by_name("failing")
    runs = c.search_runs([exp.experiment_id])
    levels = sorted(r.data.tags.get("autoseg.level") for r in runs)
    assert levels == ["campaign", "trajectory"]
    assert [r.info.status for r in runs] == ["FAILED", "FAILED"]
    assert all(r.data.tags.get("autoseg.prefect_flow_run_id") for r in runs)
    # the Prefect flow run says what differs: campaign, refiner, class set
    from prefect.client.orchestration import get_client

    with get_client(sync_client=True) as client:
        flow_run = client.read_flow_run(state.state_details.flow_run_id)
    assert flow_run.name == f"{tiny_campaign.name} | none | cm6"
    parent = next(r for r in runs if r.data.tags["autoseg.level"] == "campaign")
    assert parent.data.tags["autoseg.prefect_flow_run_id"] == str(flow_run.id)


@pytest.mark.slow
def test_deployment_rejects_out_of_bounds_parameters(prefect_harness, tiny_campaign, tmp_path):
    """The server checks the deployment's schema: batch_size and workers >= 1, as the CLI."""
    import httpx
    from prefect.settings import PREFECT_API_URL

    from deployments.deploy import deploy, load_config

    config = load_config(env={"AUTOSEG_POOL": "autoseg-bounds", "AUTOSEG_HOME": str(tmp_path)})
    ids = deploy(config, only=["campaign"])
    api = PREFECT_API_URL.value()
    schema = httpx.get(f"{api}/deployments/{ids['campaign']}", timeout=10).json()[
        "parameter_openapi_schema"
    ]["properties"]
    assert schema["batch_size"]["minimum"] == 1 and schema["workers"]["minimum"] == 1

    def create(**params):
        body = {"parameters": {"campaign": str(tiny_campaign), "out": str(tmp_path), **params}}
        return httpx.post(
            f"{api}/deployments/{ids['campaign']}/create_flow_run", json=body, timeout=10
        )

    for bad in ({"batch_size": 0}, {"batch_size": -1}, {"workers": 0}, {"ignore_below": 1.5}):
        r = create(**bad)
        assert r.status_code == 409, (bad, r.status_code, r.text)
        assert "Validation failed" in r.text, r.text
    assert create(batch_size=1, workers=1).status_code == 201  # the control: bounds, not a typo
