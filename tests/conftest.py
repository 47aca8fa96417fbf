"""Shared test configuration: an isolated home for Prefect, MLflow and caches."""

from __future__ import annotations

import os
import tempfile

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
_home = os.environ.get("AUTOSEG_TEST_HOME") or tempfile.mkdtemp(prefix="autoseg-test-")
os.environ.setdefault("PREFECT_HOME", os.path.join(_home, "prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("AUTOSEG_HOME", os.path.join(_home, "home"))

import pytest  # noqa: E402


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
