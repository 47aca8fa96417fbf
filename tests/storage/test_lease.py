"""StoreLease against Azurite and moto's S3 server: one writer per output prefix."""

from __future__ import annotations

import json
import logging
import time

import pytest

from autoseg.storage import Store
from autoseg.storage.lease import LEASE_NAME, OutputLeasedError, StoreLease, output_lease

pytestmark = pytest.mark.services


@pytest.fixture(params=["az", "s3"])
def prefix(request, az_env, s3_env):
    """An empty output prefix on Azurite or on moto's S3."""
    name = f"lease-{request.node.name.split('[')[0].replace('_', '-')[-40:]}".lower()
    if request.param == "az":
        az_env.create_container(name)
    else:
        s3_env.create_bucket(name)
    return f"{request.param}://{name}/labels/site"


def test_second_run_refuses_naming_the_first(prefix):
    first = StoreLease(Store.at(prefix), purpose="run one", flow_run_id="fr-1", heartbeat_s=0)
    with first:
        second = StoreLease(Store.at(prefix), flow_run_id="fr-2", heartbeat_s=0)
        with pytest.raises(OutputLeasedError) as err:
            second.acquire()
        text = str(err.value)
        assert "\n" not in text and "fr-1" in text and f"pid {first.record['pid']}" in text
        assert json.loads(Store.at(prefix).read_bytes(LEASE_NAME))["token"] == first.record["token"]
    assert not Store.at(prefix).exists(LEASE_NAME)  # gone after the run
    with StoreLease(Store.at(prefix), flow_run_id="fr-2", heartbeat_s=0):  # now free
        pass


def test_lease_removed_on_failure(prefix):
    with pytest.raises(RuntimeError), output_lease(prefix, flow_run_id="boom"):
        assert Store.at(prefix).exists(LEASE_NAME)
        raise RuntimeError("the run failed")
    assert not Store.at(prefix).exists(LEASE_NAME)


def test_stale_lease_is_taken_over_with_a_warning(prefix, caplog):
    past = time.time() - 1000
    dead = StoreLease(Store.at(prefix), flow_run_id="old", heartbeat_s=0, clock=lambda: past)
    dead.acquire()  # never released: a run killed on another machine
    fresh = StoreLease(Store.at(prefix), flow_run_id="new", heartbeat_s=0, stale_after_s=300)
    with caplog.at_level(logging.WARNING, "autoseg.storage.lease"), fresh:
        assert fresh.took_over is not None and fresh.took_over["flow_run_id"] == "old"
        assert "took over the stale lease" in caplog.text and "no heartbeat for 1" in caplog.text
        held = json.loads(Store.at(prefix).read_bytes(LEASE_NAME))
        assert held["token"] == fresh.record["token"]
        assert not dead.heartbeat() and dead.lost  # the old holder finds out at its next beat
    assert not Store.at(prefix).exists(LEASE_NAME)


def test_live_lease_is_not_stale_and_heartbeats(prefix):
    with StoreLease(Store.at(prefix), heartbeat_s=0.3) as lease:
        first = json.loads(Store.at(prefix).read_bytes(LEASE_NAME))["heartbeat"]
        time.sleep(1.2)
        later = json.loads(Store.at(prefix).read_bytes(LEASE_NAME))["heartbeat"]
        assert later > first and not lease.lost
        other = StoreLease(Store.at(prefix), heartbeat_s=0, stale_after_s=0.5)
        with pytest.raises(OutputLeasedError):  # its heartbeat is fresh
            other.acquire()


def test_dead_holder_on_this_host_is_stale(prefix):
    lease = StoreLease(Store.at(prefix), heartbeat_s=0)
    assert lease.stale({"heartbeat": time.time(), "host": lease.record["host"], "pid": 2**22 + 7})
    assert lease.stale({"heartbeat": time.time(), "host": "elsewhere", "pid": 2**22 + 7}) is None
    # a run killed (kill -9) on this host a moment ago: its fresh heartbeat does not save it
    gone = {**lease.record, "token": "dead", "pid": 2**22 + 7, "heartbeat": time.time()}
    Store.at(prefix).write_bytes(LEASE_NAME, json.dumps(gone).encode())
    with lease:
        assert lease.took_over is not None and lease.took_over["token"] == "dead"
    assert not Store.at(prefix).exists(LEASE_NAME)


def test_local_output_takes_no_lease(tmp_path):
    with output_lease(str(tmp_path / "out")) as lease:
        assert lease is None


def test_autoseg_run_refuses_a_held_prefix_then_runs_and_removes_the_lease(
    az_env, tiny_campaign, tmp_path, monkeypatch, prefect_harness
):
    from typer.testing import CliRunner

    from autoseg.storage.outputs import MANIFEST
    from autoseg_app.cli import app
    from tests.storage.test_campaign_store import ARGS, upload_folder

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    az_env.create_container("leased")
    upload_folder(tiny_campaign, "az://leased/campaigns/tiny")
    out = Store.at("az://leased/labels/tiny")
    argv = ["run", "az://leased/campaigns/tiny", "--out", out.loc.url, *ARGS]
    other = StoreLease(out, purpose="another machine's run", flow_run_id="fr-other", heartbeat_s=0)
    with other:  # another machine is writing this prefix
        res = CliRunner().invoke(app, argv)
        assert res.exit_code == 2, res.output
        errors = [
            line.split("error: ", 1)[1] for line in res.output.splitlines() if "error: " in line
        ]
        assert len(errors) == 1 and errors[0].startswith("az://leased/labels/tiny is being written")
        assert "fr-other" in errors[0] and "Traceback" not in res.output
        assert set(out.list()) == {LEASE_NAME}  # nothing staged or written meanwhile
    res = CliRunner().invoke(app, argv)
    assert res.exit_code == 0, res.output
    listed = set(out.list())
    assert MANIFEST in listed and LEASE_NAME not in listed
    names = {o["name"] for o in json.loads(out.read_bytes(MANIFEST))["objects"]}
    assert LEASE_NAME not in names


def test_heartbeat_survives_a_put_whose_answer_was_lost(prefix):
    with StoreLease(Store.at(prefix), heartbeat_s=0) as lease:
        lease._etag = '"0x0000stale"'  # as if our last put went through but its answer was lost
        assert lease.heartbeat() and not lease.lost


def test_of_eight_racing_runs_exactly_one_gets_the_lease(prefix):
    import threading

    leases = [StoreLease(Store.at(prefix), flow_run_id=f"fr-{i}", heartbeat_s=0) for i in range(8)]
    won, refused = [], []
    start = threading.Barrier(len(leases))

    def race(lease: StoreLease) -> None:
        start.wait()
        try:
            won.append(lease.acquire())
        except OutputLeasedError as exc:
            refused.append(str(exc))

    threads = [threading.Thread(target=race, args=(lease,)) for lease in leases]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(won) == 1 and len(refused) == 7
    assert all(won[0].record["flow_run_id"] in why for why in refused)
    won[0].release()
    assert not Store.at(prefix).exists(LEASE_NAME)
