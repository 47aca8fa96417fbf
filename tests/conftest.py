"""Shared test configuration: an isolated home for Prefect, MLflow and caches."""

from __future__ import annotations

import gc
import os
import tempfile

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
_home = os.environ.get("AUTOSEG_TEST_HOME") or tempfile.mkdtemp(prefix="autoseg-test-")
os.environ.setdefault("PREFECT_HOME", os.path.join(_home, "prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("AUTOSEG_HOME", os.path.join(_home, "home"))

import pytest  # noqa: E402

#: fixtures that start a service beyond the venv: a test using one (directly or through another
#: fixture) is marked ``services`` at collection (``make test-fast`` leaves those out)
SERVICE_FIXTURES = {
    "prefect_harness": "a Prefect API (prefect_test_harness)",
    "stac_stack": "PostgreSQL + pgstac + stac-fastapi",
    "real_catalog": "PostgreSQL + pgstac + stac-fastapi",
    "label_studio": "a Label Studio server",
}

if os.environ.get("AUTOSEG_TEST_TIER") == "fast":
    # the venv-only tier: a flow run that was not marked `services` fails at once (connection
    # refused) instead of quietly starting Prefect's embedded server
    os.environ["PREFECT_API_URL"] = "http://127.0.0.1:9/api"


#: test folders whose every test runs flows against a Prefect API (and often MLflow, Chromium)
SERVICE_FOLDERS = ("e2e", "flows")


def pytest_collection_modifyitems(config, items):
    """Mark ``services`` the tests that use a service fixture or live in a service folder."""
    root = os.path.dirname(__file__)
    for item in items:
        uses = set(getattr(item, "fixturenames", ())) & set(SERVICE_FIXTURES)
        folder = os.path.relpath(str(item.path), root).split(os.sep)[0]
        if uses or folder in SERVICE_FOLDERS:
            item.add_marker(pytest.mark.services(*sorted(uses) or [folder]))


def pytest_collection_finish(session):
    """Move what collection imported (torch, Prefect, MLflow, ...: ~700k objects) out of the GC.

    Every full collection (pyrender calls ``gc.collect()`` for each renderer it closes) then
    scans only the objects the tests made: ~0.5 s each otherwise, 27 of the fast tier's ~110 s
    of CPU. Nothing a test makes is frozen, so its garbage is still collected.
    """
    gc.collect()
    gc.freeze()


@pytest.fixture(scope="session")
def prefect_harness():
    """A temporary Prefect API for the flows of this session (10 s to start on an idle machine;
    the 300 s cap is for the loaded 2-core one). Tests using it are marked ``services``."""
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=300):
        yield


@pytest.fixture(scope="session")
def tiny_campaign(tmp_path_factory):
    """The `tiny` synthetic campaign (1 trajectory x 4 frames at 160x128), generated once."""
    from autoseg.synth import generate_campaign

    return generate_campaign(
        tmp_path_factory.mktemp("tiny") / "campaign", seed=5, preset="tiny"
    ).parent


@pytest.fixture(scope="session")
def small_campaign(tmp_path_factory):
    """The `small` synthetic campaign (2 trajectories x 6 frames at 320x256), generated once."""
    from autoseg.synth import generate_campaign

    return generate_campaign(
        tmp_path_factory.mktemp("small") / "campaign", seed=3, preset="small"
    ).parent
