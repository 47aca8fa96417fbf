"""End-to-end fixtures: generated campaigns and a Prefect test harness for the session."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def prefect_harness():
    """A temporary Prefect API for the flows of this session (about 10 s to start)."""
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=60):
        yield


@pytest.fixture(scope="session")
def small_campaign(tmp_path_factory):
    """The `small` synthetic campaign (2 trajectories), generated once per session."""
    from autoseg.synth import generate_campaign

    return generate_campaign(tmp_path_factory.mktemp("small") / "campaign", seed=3, preset="small").parent


@pytest.fixture(scope="session")
def tiny_campaign(tmp_path_factory):
    """The `tiny` synthetic campaign (1 trajectory, a few frames)."""
    from autoseg.synth import generate_campaign

    return generate_campaign(tmp_path_factory.mktemp("tiny") / "campaign", seed=5, preset="tiny").parent
