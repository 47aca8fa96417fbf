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
