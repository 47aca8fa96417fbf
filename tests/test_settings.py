"""Where autoseg keeps its state: one settings module read by every layer."""

from __future__ import annotations

from pathlib import Path

from autoseg import settings


def test_home_and_cache_defaults_and_overrides(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert settings.home({}) == tmp_path / ".autoseg"
    assert settings.cache_dir({}) == tmp_path / ".autoseg" / "cache"
    env = {"AUTOSEG_HOME": "state", "AUTOSEG_CACHE_DIR": str(tmp_path / "rasters")}
    assert settings.home(env) == tmp_path / "state"
    assert settings.cache_dir(env) == tmp_path / "rasters"
    assert settings.cache_dir({"AUTOSEG_HOME": "state"}) == tmp_path / "state" / "cache"


def test_deployment_values_default_under_home_and_set_variables_win(tmp_path):
    values = settings.deployment_values({"AUTOSEG_HOME": str(tmp_path), "AUTOSEG_POOL": ""})
    assert values["AUTOSEG_WORKDIR"] == str(tmp_path)
    assert values["AUTOSEG_INBOX"] == str(tmp_path / "inbox")
    assert values["AUTOSEG_OUTPUTS"] == str(tmp_path / "outputs")
    assert values["AUTOSEG_POOL"] == "autoseg"  # empty: the default
    assert values["AUTOSEG_INBOX_CRON"] == "0 3 * * *"
    env = {"AUTOSEG_HOME": str(tmp_path), "AUTOSEG_INBOX": "/data/inbox", "OTHER": "x"}
    values = settings.deployment_values(env)
    assert values["AUTOSEG_INBOX"] == "/data/inbox" and values["OTHER"] == "x"


def test_every_layer_reads_the_same_defaults(tmp_path, monkeypatch):
    from autoseg_app.serve import StackConfig
    from autoseg_deployments.deploy import defaults
    from autoseg_tasks import runtime

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "h"))
    monkeypatch.delenv("AUTOSEG_CACHE_DIR", raising=False)
    assert runtime.autoseg_home() == tmp_path / "h"
    assert runtime.cache_dir() == tmp_path / "h" / "cache"
    config = StackConfig()
    assert Path(config.home) == tmp_path / "h"
    assert (config.pool, config.inbox_cron) == (settings.DEFAULT_POOL, settings.DEFAULT_INBOX_CRON)
    assert defaults({"AUTOSEG_HOME": str(tmp_path / "h")})["AUTOSEG_OUTPUTS"] == str(
        tmp_path / "h" / "outputs"
    )


def test_debug_flag():
    assert not settings.debug({}) and not settings.debug({"AUTOSEG_DEBUG": "0"})
    assert settings.debug({"AUTOSEG_DEBUG": "1"})


def test_dead_run_sweep_interval():
    import pytest

    assert settings.dead_runs_every_s({}) == 60.0
    assert settings.dead_runs_every_s({"AUTOSEG_DEAD_RUNS_EVERY_S": "5"}) == 5.0
    assert settings.dead_runs_every_s({"AUTOSEG_DEAD_RUNS_EVERY_S": "0"}) == 0.0  # off
    for bad in ("soon", "-1", "nan"):
        with pytest.raises(ValueError, match="AUTOSEG_DEAD_RUNS_EVERY_S"):
            settings.dead_runs_every_s({"AUTOSEG_DEAD_RUNS_EVERY_S": bad})
