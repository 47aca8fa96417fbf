"""Store against real servers: Azurite (adlfs) and moto's S3 server (s3fs)."""

from __future__ import annotations

import datetime as dt
import threading
import time

import pytest

from autoseg.sources.retry import RetryPolicy
from autoseg.storage import (
    StorageAccessError,
    StorageNotFoundError,
    StorageUnavailableError,
    Store,
)

pytestmark = pytest.mark.services


def _round_trip(store: Store) -> None:
    store.write_bytes("t01/frames/000001.png", b"\x89PNG one")
    store.write_bytes("campaign.yaml", b"name: x\n")
    listed = store.list()
    assert sorted(listed) == ["campaign.yaml", "t01/frames/000001.png"]
    assert listed["campaign.yaml"].size == 8 and listed["campaign.yaml"].etag
    assert store.read_bytes("t01/frames/000001.png") == b"\x89PNG one"
    assert store.sub("t01").list().keys() == {"frames/000001.png"}
    store.write_bytes("campaign.yaml", b"name: y\n")  # a put replaces the whole object
    assert store.read_bytes("campaign.yaml") == b"name: y\n"
    assert store.list()["campaign.yaml"].etag != listed["campaign.yaml"].etag
    store.remove("campaign.yaml")
    assert not store.exists("campaign.yaml")
    assert Store(store.loc.child("absent"), store.fs).list() == {}


def test_azurite_round_trip(az_env):
    az_env.create_container("roundtrip")
    _round_trip(Store.at("az://roundtrip/campaigns/site"))


def test_s3_round_trip(s3_env):
    s3_env.create_bucket("roundtrip")
    _round_trip(Store.at("s3://roundtrip/campaigns/site"))


def test_local_round_trip(tmp_path):
    _round_trip(Store.at(tmp_path / "site"))


def test_missing_container_is_one_clear_error(az_env, s3_env):
    for url in ("az://no-such-container/x", "s3://no-such-bucket/x"):
        with pytest.raises(StorageNotFoundError) as err:
            Store.at(url).list()
        assert str(err.value).startswith(url.rsplit("/", 1)[0]) and "\n" not in str(err.value)


def test_expired_sas_token_is_one_clear_error(azurite, monkeypatch):
    azurite.create_container("expired")
    env = azurite.sas_env("expired", dt.datetime.now(dt.UTC) - dt.timedelta(hours=1))
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    with pytest.raises(StorageAccessError) as err:
        Store.at("az://expired/c").list()
    msg = str(err.value)
    assert "HTTP 403" in msg and "AZURE_STORAGE_CONNECTION_STRING" in msg
    assert "sig=" not in msg and "\n" not in msg
    # control: the same container with a token still valid lists fine
    env = azurite.sas_env("expired", dt.datetime.now(dt.UTC) + dt.timedelta(hours=1))
    monkeypatch.setenv("AZURE_STORAGE_CONNECTION_STRING", env["AZURE_STORAGE_CONNECTION_STRING"])
    assert Store.at("az://expired/c").list() == {}


def test_a_store_down_for_a_while_is_retried(az_env):
    az_env.create_container("outage")
    store = Store.at("az://outage/p")
    store.write_bytes("a.txt", b"before")
    az_env.stop()
    restart = threading.Timer(3.0, az_env.start)
    restart.start()
    t0 = time.monotonic()
    try:
        assert store.read_bytes("a.txt") == b"before"
    finally:
        restart.join()
    assert time.monotonic() - t0 >= 3.0  # it really waited for the restart


def test_a_store_that_stays_down_fails_after_the_retries(az_env):
    az_env.create_container("down")
    store = Store.at("az://down/p", policy=RetryPolicy(attempts=3, base_delay_s=0.05))
    store.write_bytes("a.txt", b"x")
    az_env.stop()
    try:
        with pytest.raises(StorageUnavailableError, match="unreachable"):
            store.read_bytes("a.txt")
    finally:
        az_env.start()
