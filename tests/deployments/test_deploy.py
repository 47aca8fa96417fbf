"""Every deployment of deployments/prefect.yaml applies to a real Prefect server with its form.

The Run form of the Prefect UI is the deployment's parameter schema, generated from the flow's
signature: each deployment must apply, and its form must ask for what the flow needs.
"""

from __future__ import annotations

import httpx
import pytest


@pytest.mark.slow
@pytest.mark.services
def test_every_deployment_applies_with_the_form_its_flow_needs(prefect_harness, tmp_path):
    from prefect.settings import PREFECT_API_URL

    from deployments.deploy import deploy, load_config

    config = load_config(env={"AUTOSEG_POOL": "autoseg-forms", "AUTOSEG_HOME": str(tmp_path)})
    names = [d["name"] for d in config["deployments"]]
    assert names == ["campaign", "experiment", "train", "inbox"]
    ids = deploy(config)
    assert sorted(ids) == sorted(names)
    api = PREFECT_API_URL.value()
    required = {
        "campaign": {"campaign", "out"},
        "experiment": {"kind", "campaign", "out"},
        "train": {"dataset", "out"},
        "inbox": set(),  # filled from the deployment's own parameters (inbox, out_root)
    }
    for name, need in required.items():
        dep = httpx.get(f"{api}/deployments/{ids[name]}", timeout=10).json()
        schema = dep["parameter_openapi_schema"]
        assert need <= set(schema.get("required", [])), (name, schema.get("required"))
        assert dep["enforce_parameter_schema"] is True, name
    train = httpx.get(f"{api}/deployments/{ids['train']}", timeout=10).json()
    props = train["parameter_openapi_schema"]["properties"]
    assert {"labels", "test", "weights", "track"} <= set(props), sorted(props)
    # a run without the dataset is refused by the server, before any worker sees it
    r = httpx.post(
        f"{api}/deployments/{ids['train']}/create_flow_run",
        json={"parameters": {"out": str(tmp_path / "model")}},
        timeout=10,
    )
    assert r.status_code == 409 and "Validation failed" in r.text, (r.status_code, r.text)
    ok = httpx.post(
        f"{api}/deployments/{ids['train']}/create_flow_run",
        json={"parameters": {"dataset": str(tmp_path / "run"), "out": str(tmp_path / "model")}},
        timeout=10,
    )
    assert ok.status_code == 201, ok.text  # the control: the same call with the dataset
