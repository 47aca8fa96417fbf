"""Parsing locations and choosing credentials: no server needed."""

from __future__ import annotations

from pathlib import Path

import pytest

from autoseg.storage import LocationError, NoCredentialError, is_remote, parse_location
from autoseg.storage.credentials import storage_options


@pytest.mark.parametrize(
    ("text", "kind", "bucket", "prefix", "account"),
    [
        ("az://labels/campaigns/site-2025-06/", "az", "labels", "campaigns/site-2025-06", None),
        ("abfs://labels@acct.dfs.core.windows.net/c", "az", "labels", "c", "acct"),
        ("abfss://labels@acct.dfs.core.windows.net/", "az", "labels", "", "acct"),
        ("s3://bucket/a/b", "s3", "bucket", "a/b", None),
        ("gs://bucket", "gs", "bucket", "", None),
    ],
)
def test_object_store_urls(text, kind, bucket, prefix, account):
    loc = parse_location(text)
    assert (loc.kind, loc.bucket, loc.prefix, loc.account) == (kind, bucket, prefix, account)
    assert is_remote(text)
    assert loc.child("t01", "frames.csv").fs_path == "/".join(
        p for p in (bucket, prefix, "t01/frames.csv") if p
    )


def test_paths_and_file_urls_are_local(tmp_path):
    for text in (str(tmp_path), tmp_path, tmp_path.as_uri()):
        loc = parse_location(text)
        assert loc.is_local and loc.path == tmp_path.resolve()
        assert not is_remote(text)
    assert parse_location("relative/dir").path == Path("relative/dir").resolve()


@pytest.mark.parametrize(
    "text",
    [
        "ftp://host/x",
        "az:///nobucket",
        "s3://b/../up",
        "az://c/x?sv=2020&sig=SECRET",
        "s3://k:SECRET@b/x",
    ],
)
def test_bad_locations_fail_in_one_line_without_the_secret(text):
    with pytest.raises(LocationError) as err:
        parse_location(text)
    assert "SECRET" not in str(err.value) and "\n" not in str(err.value)


def test_azure_credentials_come_from_the_environment_only():
    loc = parse_location("az://c/p")
    assert storage_options(loc, {"AZURE_STORAGE_CONNECTION_STRING": "X"}) == {
        "connection_string": "X"
    }
    key = {"AZURE_STORAGE_ACCOUNT_NAME": "a", "AZURE_STORAGE_ACCOUNT_KEY": "k"}
    assert storage_options(loc, key) == {"account_name": "a", "account_key": "k"}
    sas = {"AZURE_STORAGE_ACCOUNT_NAME": "a", "AZURE_STORAGE_SAS_TOKEN": "?sv=1&sig=s"}
    assert storage_options(loc, sas) == {"account_name": "a", "sas_token": "sv=1&sig=s"}
    with pytest.raises(NoCredentialError, match="AZURE_STORAGE_CONNECTION_STRING"):
        storage_options(loc, {})


def test_s3_endpoint_and_region_from_the_environment():
    loc = parse_location("s3://b/p")
    env = {"AWS_ENDPOINT_URL": "http://127.0.0.1:9000", "AWS_DEFAULT_REGION": "eu-west-1"}
    assert storage_options(loc, env) == {
        "endpoint_url": "http://127.0.0.1:9000",
        "client_kwargs": {"region_name": "eu-west-1"},
    }
    assert storage_options(loc, {}) == {}
