"""The inbox watching a bucket prefix (Azurite): readiness, exactly-once, no credential in sight."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from autoseg import inbox as lib
from autoseg.storage import Store

pytestmark = pytest.mark.services


def _files(folder: Path) -> list[tuple[str, Path]]:
    return [(f.relative_to(folder).as_posix(), f) for f in sorted(folder.rglob("*")) if f.is_file()]


def test_bucket_inbox_waits_for_the_upload_then_submits_once(az_env, tiny_campaign, tmp_path):
    from autoseg_flows.inbox import validate_campaign

    az_env.create_container("inbox")
    url = "az://inbox/field"
    camp = Store.at(f"{url}/site-a")
    ledger = lib.Ledger.load(tmp_path / "state" / "ledger.json")
    files = _files(tiny_campaign)
    frames = [(r, f) for r, f in files if "/frames/" in r]
    rest = [(r, f) for r, f in files if "/frames/" not in r]

    def scan() -> lib.Decision:
        [d] = lib.plan(url, ledger, validate_campaign)
        ledger.save()
        return d

    for rel, f in rest + frames[:2]:  # a partial upload: csv lists frames not there yet
        camp.upload(rel, f)
    first = scan()
    assert first.action == "waiting" and "2 of 4 listed frames not there yet" in first.reason
    assert scan().action == "waiting"  # still partial: never started
    for rel, f in frames[2:]:
        camp.upload(rel, f)
    assert scan().reason == "complete, waiting one more scan for it to stay unchanged"
    ready = scan()
    assert ready.action == "submit" and ready.path == f"{url}/site-a" and ready.key
    lib.record_submitted(ledger, ready, "run-1")
    assert scan().action == "known"  # exactly once per version
    assert lib.pending(url, ledger) == []
    camp.write_bytes("campaign.yaml", (tiny_campaign / "campaign.yaml").read_bytes() + b"\n")
    assert scan().action == "waiting"  # changed: must stay unchanged one scan
    changed = scan()
    assert changed.action == "submit" and changed.key != ready.key
    assert lib.output_folder("az://inbox/labels", changed) == (
        f"az://inbox/labels/site-a/{changed.key[:12]}"
    )
    text = (tmp_path / "state" / "ledger.json").read_text()
    assert "AccountKey" not in text and "devstoreaccount1" not in text
    assert json.loads(text)["campaigns"]["site-a"]["history"][0]["flow_run_id"] == "run-1"


def test_ready_marker_starts_a_bucket_campaign_at_the_first_scan(az_env, tiny_campaign, tmp_path):
    az_env.create_container("marker")
    camp = Store.at("az://marker/in/site-b")
    for rel, f in _files(tiny_campaign):
        camp.upload(rel, f)
    ledger = lib.Ledger.load(tmp_path / "ledger.json")
    [waiting] = lib.plan("az://marker/in", ledger, lambda _: None)
    assert waiting.action == "waiting"  # control: without the marker, one more scan
    camp.write_bytes("READY", b"")
    ledger = lib.Ledger.load(tmp_path / "other.json")
    [d] = lib.plan("az://marker/in", ledger, lambda _: None)
    assert d.action == "submit"


def test_a_bucket_campaign_read_with_a_sas_token_is_validated_without_leaking_it(
    azurite, tiny_campaign, tmp_path, monkeypatch
):
    import datetime as dt

    from autoseg_flows.inbox import validate_campaign

    azurite.create_container("badsas")
    store = azurite.client().get_container_client("badsas")
    for rel, f in _files(tiny_campaign):
        store.upload_blob(f"in/site-c/{rel}", f.read_bytes(), overwrite=True)
    store.upload_blob("in/site-c/READY", b"", overwrite=True)
    ok = azurite.sas_env("badsas", dt.datetime.now(dt.UTC) + dt.timedelta(hours=1))
    for k, v in ok.items():
        monkeypatch.setenv(k, v)
    monkeypatch.setenv("AUTOSEG_CACHE_DIR", str(tmp_path / "cache"))
    ledger = lib.Ledger.load(tmp_path / "ledger.json")
    [d] = lib.plan("az://badsas/in", ledger, validate_campaign)
    assert d.action == "submit"  # a valid token: staged and validated
    assert "sig=" not in json.dumps(ledger.entries["site-c"].__dict__)
