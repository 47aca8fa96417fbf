"""Session fixtures: Azurite and moto's S3 server on 127.0.0.1, started once, stopped at the end.

Every test module that uses them is marked ``services`` (``pytestmark``).
"""

from __future__ import annotations

import os

import pytest

from tests.storage.servers import Azurite, MotoS3


def _unavailable(why: str) -> None:
    """Skip, saying why; in CI (``AUTOSEG_REQUIRE_STORES=1``, set by .ci/run) fail instead, so a
    server that did not install never passes as skipped tests."""
    if os.environ.get("AUTOSEG_REQUIRE_STORES") == "1":
        pytest.fail(f"{why} (AUTOSEG_REQUIRE_STORES=1: the storage servers must run here)")
    pytest.skip(why)


@pytest.fixture(scope="session")
def azurite(tmp_path_factory):
    """A running Azurite blob service (skips, saying why, when Azurite is not installed)."""
    why = Azurite.available()
    if why:
        _unavailable(why)
    server = Azurite(tmp_path_factory.mktemp("azurite"))
    server.start()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def moto_s3(tmp_path_factory):
    """A running moto S3 server."""
    why = MotoS3.available()
    if why:
        _unavailable(why)
    server = MotoS3(tmp_path_factory.mktemp("moto"))
    server.start()
    yield server
    server.stop()


@pytest.fixture
def az_env(azurite, monkeypatch):
    """The process environment pointed at Azurite (development account key)."""
    for k, v in azurite.env.items():
        monkeypatch.setenv(k, v)
    return azurite


@pytest.fixture
def s3_env(moto_s3, monkeypatch):
    """The process environment pointed at the moto S3 server."""
    for k, v in moto_s3.env.items():
        monkeypatch.setenv(k, v)
    return moto_s3
