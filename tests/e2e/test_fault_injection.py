"""Faults injected into real runs (issue 12): kill -9, a faulty STAC API, a Dask worker killed,
a full disk at a random point, a corrupted cache file. Each test counts what was lost: nothing.

"Byte-identical" is :func:`tests.faults.output_digest`: every file of ``OUT`` (and of the
terrain cache, GeoTIFFs included) byte for byte, except the JSON keys that measure the run
(``timings``, ``frames.reused``); the lock file and its holder record are not outputs.
The 20-kill figure of docs/reliability.md comes from ``bench/bench_hostile.py --runs``; this
module kills :data:`KILLS` times (``AUTOSEG_FAULT_KILLS``) to keep its time to a few minutes.
"""

from __future__ import annotations

import os
import random
import re
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from tests.faults import (
    FaultProxy,
    Timeline,
    autoseg_command,
    differences,
    fill,
    hung_autoseg_command,
    kill_and_rerun,
    kill_points,
    output_digest,
    timed_run,
    tmpfs,
)

pytestmark = pytest.mark.slow

KILLS = int(os.environ.get("AUTOSEG_FAULT_KILLS", "5"))
NOTHING = {"missing": [], "extra": [], "different": []}


@pytest.fixture(scope="module")
def prefect_api(prefect_harness) -> str:
    """The session's Prefect API, for ``autoseg run`` subprocesses (no embedded server each)."""
    from prefect.settings import PREFECT_API_URL

    return str(PREFECT_API_URL.value())


def _env(api: str, home: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MLFLOW_TRACKING")}
    env.update(PREFECT_API_URL=api, AUTOSEG_HOME=str(home), PYTHONUNBUFFERED="1")
    return env


def _temporaries(*roots: Path) -> list[Path]:
    return [p for r in roots if r.exists() for p in r.rglob("*") if ".tmp" in p.name]


@dataclass
class Reference:
    """An uninterrupted run of the tiny campaign: what every faulty run must reproduce."""

    home: Path  # AUTOSEG_HOME shared by the module's runs (the fingerprint names its cache)
    env: dict[str, str]
    out: Path
    digest: dict[str, str]
    terrain: dict[str, str]
    timeline: Timeline  # start-up, work, and when its files appeared

    @property
    def work_s(self) -> float:
        return self.timeline.work_s

    @property
    def terrain_root(self) -> Path:
        return self.home / "cache" / "terrain"


@pytest.fixture(scope="module")
def reference(prefect_api, tiny_campaign, tmp_path_factory) -> Reference:
    home = tmp_path_factory.mktemp("fault-home")
    env = _env(prefect_api, home)
    out = tmp_path_factory.mktemp("fault-ref") / "out"
    timeline = timed_run(autoseg_command(tiny_campaign, out), out, env)
    terrain = output_digest(home / "cache" / "terrain")
    assert any(k.endswith(".tif") for k in terrain) and len(output_digest(out)) > 20
    return Reference(home, env, out, output_digest(out), terrain, timeline)


def _unfinished_runs(api: str) -> dict[str, str | None]:
    """Flow runs (campaign and trajectory) still RUNNING / PENDING, with the process each
    recorded: a killed run's, unless a rerun closed it."""
    from prefect.client.orchestration import get_client
    from prefect.settings import PREFECT_API_URL, temporary_settings

    with temporary_settings({PREFECT_API_URL: api}), get_client(sync_client=True) as client:
        runs = client.read_flow_runs(limit=200)
    return {str(r.id): r.infrastructure_pid for r in runs if r.state and not r.state.is_final()}


# -- (a) kill -9 --------------------------------------------------------------------------------


def test_kill_9_at_random_points_then_a_rerun_is_byte_identical(reference, tiny_campaign, tmp_path):
    """SIGKILL at seeded random points spread over the run (uniform over its work, anchored on
    its progress; every 4th in its start-up), then a rerun: nothing lost, no flow run left
    RUNNING."""
    out = tmp_path / "out"
    command = autoseg_command(tiny_campaign, out)
    rng = random.Random(20261215)
    kills, orphans = [], 0
    unfinished = _unfinished_runs(reference.env["PREFECT_API_URL"])  # other tests'
    for i, point in enumerate(kill_points(rng, KILLS, reference.timeline)):
        shutil.rmtree(out, ignore_errors=True)
        if i % 2 == 0:  # half the kills may land while the terrain is prepared
            shutil.rmtree(reference.terrain_root)
        kill = kill_and_rerun(command, out, point.delay_s, reference.env, point=point)
        assert kill.rerun_rc == 0, kill.rerun_output
        assert differences(reference.digest, output_digest(out)) == NOTHING, kill
        assert differences(reference.terrain, output_digest(reference.terrain_root)) == NOTHING
        assert _temporaries(out, reference.home / "cache") == []
        m = re.search(r"(\d+) labelled, (\d+) reused, 0 failed", kill.rerun_output)
        assert m, kill.rerun_output
        left = {
            k: v for k, v in _unfinished_runs(reference.env["PREFECT_API_URL"]).items()
            if k not in unfinished
        }  # fmt: skip
        # a start-up kill after Prefect created the flow run, before the flow's first line,
        # too: its flow run names the process from its creation (autoseg run's tag)
        assert not left, (point, left)
        unfinished.update(left)
        orphans += len(left)
        where = "exited" if not kill.landed else (
            f"{kill.files_at_kill} files" if kill.locked_at_kill else "before lock"
        )  # fmt: skip
        kills.append((where, kill.landed, int(m.group(1)), int(m.group(2))))
    t = reference.timeline
    print(f"\nFIGURES kill -9: start-up {t.to_lock_s:.1f} s, work {t.work_s:.1f} s, "
          f"{t.total_files} files; (where, landed, relabelled, reused) {kills}; flow runs left "
          f"RUNNING {orphans}")  # fmt: skip
    assert sum(k[1] for k in kills) >= KILLS - 1  # by progress, the kills fall inside the run


def test_kill_9_before_the_lock_then_a_rerun_marks_its_flow_run_crashed(
    reference, tiny_campaign, tmp_path
):
    """kill -9 once the run's flow run names its process, before (or as) it takes OUT's lock:
    Prefect shows it RUNNING; the rerun on that OUT marks it CRASHED (it stayed RUNNING before)."""
    import socket

    from prefect.client.orchestration import get_client
    from prefect.client.schemas.sorting import FlowRunSort
    from prefect.settings import PREFECT_API_URL, temporary_settings

    out = tmp_path / "out"
    command = autoseg_command(tiny_campaign, out)
    proc = subprocess.Popen(
        command, env=reference.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    process = f"{socket.gethostname()}:{proc.pid}"
    api = reference.env["PREFECT_API_URL"]
    with temporary_settings({PREFECT_API_URL: api}), get_client(sync_client=True) as client:
        victim = None
        deadline = time.monotonic() + 300
        while victim is None and proc.poll() is None and time.monotonic() < deadline:
            recent = client.read_flow_runs(sort=FlowRunSort.EXPECTED_START_TIME_DESC, limit=10)
            victim = next((r for r in recent if r.infrastructure_pid == process), None)
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert victim is not None, "the run never recorded its process in its flow run"
        locked = (out / ".autoseg.lock.json").exists()
        assert client.read_flow_run(victim.id).state.type.value == "RUNNING"  # what kill -9 left
    res = subprocess.run(
        command, env=reference.env, capture_output=True, text=True, timeout=300, check=False
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert differences(reference.digest, output_digest(out)) == NOTHING
    with temporary_settings({PREFECT_API_URL: api}), get_client(sync_client=True) as client:
        state = client.read_flow_run(victim.id).state
    assert state.type.value == "CRASHED" and f"pid {proc.pid}" in state.message
    stage = "while writing its output" if locked else "before it took its output folder's lock"
    assert stage in state.message
    print(f"\nFIGURES kill -9 before the lock: lock taken at the kill: {locked}; rerun marked "
          f"the flow run {state.type.value}: {state.message}")  # fmt: skip


@pytest.mark.parametrize("first", ["relative", "absolute"])
def test_kill_9_before_the_flow_s_first_line_is_closed_by_a_rerun_from_anywhere(
    reference, tiny_campaign, tmp_path, first
):
    """kill -9 after Prefect created the run's flow run, before the flow's first line (held open:
    that line hangs), with ``--out`` spelt one way (relative through a symlink from folder A, or
    absolute); the rerun spells it the other way from folder B and marks the flow run CRASHED."""
    import socket

    from prefect.client.orchestration import get_client
    from prefect.settings import PREFECT_API_URL, temporary_settings

    from autoseg_flows.dead_runs import PROCESS_TAG

    real, a, b = (tmp_path / d for d in ("real", "a", "b"))
    for d in (real, a, b):
        d.mkdir()
    (a / "link").symlink_to(real)
    out = (real / "out").resolve()
    spelt = {"relative": (a, "link/out"), "absolute": (b, str(out))}
    (cwd, victim_out), (rerun_cwd, rerun_out) = (
        spelt[first], spelt["absolute" if first == "relative" else "relative"]
    )  # fmt: skip
    marker = tmp_path / "in-the-first-line"
    proc = subprocess.Popen(
        hung_autoseg_command(marker, tiny_campaign, victim_out), cwd=cwd, env=reference.env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    deadline = time.monotonic() + 300
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert marker.exists(), "the run never reached its flow's first line"
    api = reference.env["PREFECT_API_URL"]
    with temporary_settings({PREFECT_API_URL: api}), get_client(sync_client=True) as client:
        mine = [r for r in client.read_flow_runs(limit=200) if r.parameters.get("out") in (
            victim_out, str(out)
        )]  # fmt: skip
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert len(mine) == 1, mine
        victim = mine[0]
        # what the kill left: RUNNING, no infrastructure_pid; only the creation's tag names it
        assert (victim.state.type.value, victim.infrastructure_pid) == ("RUNNING", None)
        assert victim.parameters["out"] == str(out)  # recorded resolved
        assert victim.tags == [f"{PROCESS_TAG}{socket.gethostname()}:{proc.pid}"]
    res = subprocess.run(
        autoseg_command(tiny_campaign, rerun_out), cwd=rerun_cwd, env=reference.env,
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr
    assert differences(reference.digest, output_digest(out)) == NOTHING
    with temporary_settings({PREFECT_API_URL: api}), get_client(sync_client=True) as client:
        state = client.read_flow_run(victim.id).state
    assert state.type.value == "CRASHED", state
    assert state.message == f"killed (pid {proc.pid}) before it took its output folder's lock"
    print(f"\nFIGURES kill -9 before the flow's first line (--out {first} first): rerun with "
          f"--out {rerun_out!r} from another folder marked it {state.type.value}")  # fmt: skip


# -- (e) a corrupted cache file -----------------------------------------------------------------


def _flip(path: Path, rng: random.Random, n: int = 8) -> None:
    data = bytearray(path.read_bytes())
    for offset in rng.sample(range(len(data) // 4, len(data)), n):  # past the TIFF header
        data[offset] ^= 0xFF
    path.write_bytes(bytes(data))


def test_a_corrupted_terrain_cache_is_detected_and_rebuilt(reference, tiny_campaign, tmp_path):
    """Bytes flipped in one cached GeoTIFF, another truncated: the run rebuilds, never uses them."""
    from autoseg.site import TERRAIN_FILES, terrain_damage

    (folder,) = [p for p in reference.terrain_root.iterdir() if p.is_dir()]
    out = tmp_path / "out"
    assert terrain_damage(folder, TERRAIN_FILES) is None  # the control: a whole folder passes
    rng = random.Random(7)
    _flip(folder / "landcover.tif", rng)
    with (folder / "elevation.tif").open("r+b") as f:
        f.truncate(f.seek(0, 2) // 2)
    assert "landcover.tif does not match its SHA-256" in terrain_damage(folder, TERRAIN_FILES)
    res = subprocess.run(
        autoseg_command(tiny_campaign, out, "--verbose"),
        env=reference.env, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr
    assert "is damaged (landcover.tif does not match its SHA-256): rebuilding" in res.stderr
    assert differences(reference.terrain, output_digest(reference.terrain_root)) == NOTHING
    assert differences(reference.digest, output_digest(out)) == NOTHING


def test_a_corrupted_raster_cache_entry_is_discarded_and_fetched_again(tmp_path, caplog):
    """The acquisition cache: a damaged COG (or one without its sidecar) is never read."""
    from affine import Affine

    from autoseg.sources.base import GeoRaster
    from autoseg.sources.cache import CacheKey, RasterCache

    cache = RasterCache(tmp_path / "layers")
    key = CacheKey("test", "c", "data", (0.0, 0.0, 64.0, 64.0), "EPSG:32616", 1.0, None)
    data = np.arange(64 * 64, dtype=np.uint8).reshape(1, 64, 64)
    raster = GeoRaster(data, Affine(1, 0, 0, 0, -1, 64), "EPSG:32616", 255, scheme="io-lulc")
    path = cache.put(key, raster)
    assert cache.damage(key) is None and np.array_equal(cache.get(key).data, data)
    _flip(path, random.Random(3), n=4)
    with caplog.at_level("WARNING"):
        assert cache.get(key) is None  # discarded: the provider fetches it again
    assert "does not match its SHA-256" in caplog.text and not path.exists()
    path = cache.put(key, raster)
    path.with_suffix(".json").unlink()  # killed between the COG's rename and its sidecar
    assert cache.get(key) is None and not path.exists()


# -- (d) disk full at a random point ------------------------------------------------------------

FILLS = int(os.environ.get("AUTOSEG_FAULT_FILLS", "2"))


def test_disk_full_at_random_points_stops_in_one_line_and_a_rerun_completes(
    reference, tiny_campaign
):
    """A real tmpfs left with a seeded random share of the room the outputs need."""
    pages = [-(-p.stat().st_size // 4096) * 4096 for p in reference.out.rglob("*") if p.is_file()]
    total = sum(pages)
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root: the disk-full test needs one")
    rng = random.Random(11)
    figures = []
    for _ in range(FILLS):
        room = int(rng.uniform(0.05, 0.95) * total)
        with tmpfs(f"{2 * total // 1024 + 512}k") as mount:
            out = mount / "out"
            filler = fill(mount, room)
            command = autoseg_command(tiny_campaign, out)
            res = subprocess.run(
                command, env=reference.env, capture_output=True, text=True, timeout=300
            )
            text = res.stdout + res.stderr
            assert res.returncode == 2, text
            errors = [ln.split("\r")[-1] for ln in text.splitlines() if "rror" in ln]
            assert len(errors) == 1 and "Traceback" not in text, text
            assert errors[0].startswith(f"error: the output folder {out} is full"), errors[0]
            # nothing half-written: each file left is whole (that of the reference), but the
            # stop record metrics.json; each frame with a record has all its images
            got = output_digest(out)
            assert _temporaries(out) == []
            assert [k for k in got if got[k] != reference.digest.get(k)] in ([], ["metrics.json"])
            for record in got:
                if "/records/" in record:
                    tid, _, stem = record.partition("/records/")
                    for kind in ("labels", "projected", "confidence", "overlays"):
                        assert f"{tid}/{kind}/{stem[:-5]}.png" in got
            figures.append((room, len(got), errors[0].split(": ", 1)[1][:120]))
            filler.unlink()  # room again: the rerun completes
            res = subprocess.run(
                command, env=reference.env, capture_output=True, text=True, timeout=300
            )
            assert res.returncode == 0, res.stdout + res.stderr
            assert differences(reference.digest, output_digest(out)) == NOTHING
    print(f"\nFIGURES disk full: outputs {total} B in pages; (room, files left, error) {figures}")


# -- (c) a Dask worker killed -------------------------------------------------------------------


def test_a_dask_worker_killed_mid_campaign_loses_no_frame(
    reference, tiny_campaign, tmp_path, monkeypatch
):
    """``--dask``: one of two worker processes SIGKILLed while it labels; the campaign completes."""
    import threading

    from distributed import Client, LocalCluster

    from autoseg_flows.campaign import campaign_flow

    monkeypatch.setenv("AUTOSEG_HOME", str(reference.home))  # the workers inherit it
    out = tmp_path / "out"
    records = out / "t01_along_river" / "records"
    killed: list[tuple[str, int, int]] = []
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        pids = client.run(os.getpid)
        stop = threading.Event()

        def kill_a_busy_worker() -> None:
            while not stop.is_set():
                busy = [a for a, keys in client.processing().items() if keys]
                finished = len(list(records.glob("*.json"))) if records.exists() else 0
                if busy and finished:
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    killed.append((busy[0], pids[busy[0]], finished))
                    return
                time.sleep(0.01)

        killer = threading.Thread(target=kill_a_busy_worker, daemon=True)
        killer.start()
        try:
            result = campaign_flow(
                str(tiny_campaign),
                str(out),
                batch_size=1,
                track=False,
                dask_address=cluster.scheduler_address,
            )
        finally:
            stop.set()
            killer.join()
        after = client.run(os.getpid)
    assert killed, "no worker was busy after the first frame: nothing was killed"
    assert killed[0][1] not in after.values()  # that process is gone (the nanny started another)
    assert result["frames"]["done"] == 4 and result["frames"]["failed"] == 0
    assert differences(reference.digest, output_digest(out)) == NOTHING
    print(f"\nFIGURES dask: killed worker {killed[0]} (address, pid, frames finished before)")


# -- (b) a faulty STAC API ----------------------------------------------------------------------

#: Dynamic World id -> Impact Observatory id (as tests/sources/test_campaign_stac.py publishes)
DW_TO_IO = np.array([1, 2, 11, 4, 5, 11, 7, 8, 9], dtype=np.uint8)


@dataclass
class Stac:
    stack: object
    proxy: FaultProxy


@pytest.fixture(scope="module")
def stac(tiny_campaign, tmp_path_factory):
    """The real stac-fastapi-pgstac stack, the tiny campaign's land cover published as
    ``io-lulc-annual-v02``, and a :class:`FaultProxy` in front of the API."""
    import rasterio

    import tests.stac as server

    data = tmp_path_factory.mktemp("fault-stac")
    stack = server.StacStack(data)
    try:
        stack.start()
    except Exception as e:  # noqa: BLE001 - fail with the reason, never skip
        pytest.fail(f"the local STAC stack did not start: {e}", pytrace=False)
    proxy = FaultProxy(stack.api.url).start()
    try:
        with rasterio.open(tiny_campaign / "rasters" / "landcover_dw_10m.tif") as ds:
            dw, crs, transform = ds.read(1), ds.crs, ds.transform
        io_lulc = np.where(dw == 255, 0, DW_TO_IO[np.minimum(dw, 8)]).astype(np.uint8)
        path = server.write_cog(data / "io_lulc_2024.tif", io_lulc, crs.to_string(), transform, 0)
        item = server.cog_item(
            path, f"{stack.cog_url}/io_lulc_2024.tif", "io-lulc-annual-v02", "data",
            "tiny-io-2024", "2024-01-01T00:00:00Z",
            start_end=("2024-01-01T00:00:00Z", "2024-12-31T23:59:59Z"),
        )  # fmt: skip
        stack.publish([server.collection("io-lulc-annual-v02")], [item])
        yield Stac(stack, proxy)
    finally:
        proxy.stop()
        stack.stop()


def _stac_campaign(tiny_campaign: Path, dest: Path, url: str, retries: str) -> Path:
    """A copy of the tiny campaign whose land cover comes from the STAC API at ``url``."""
    shutil.copytree(tiny_campaign, dest)
    text = (dest / "campaign.yaml").read_text()
    local = (
        "    provider: local\n    path: rasters/landcover_dw_10m.tif\n    scheme: dynamic-world\n"
    )
    assert local in text
    remote = (
        f"    provider: planetary-computer\n    collection: io-lulc-annual-v02\n    url: {url}\n"
        "    sign: none\n    resolution_m: 10\n    dates: [2024-01-01, 2024-12-31]\n"
        f"    retries: {retries}\n"
    )
    (dest / "campaign.yaml").write_text(text.replace(local, remote))
    return dest


def _fresh_caches(env: dict[str, str]) -> None:
    shutil.rmtree(Path(env["AUTOSEG_HOME"]) / "cache", ignore_errors=True)
    shutil.rmtree(env["AUTOSEG_CACHE_DIR"], ignore_errors=True)


def test_stac_bursts_and_a_30_s_outage_are_retried_and_the_run_completes(
    stac, prefect_api, tiny_campaign, tmp_path
):
    """503 x 2 on the collection, 429 x 2 on the search, 503 x 3 on the COG, then the API dies
    under the next search and stays down 30 s: the retries outlast it; outputs as without faults."""
    retries = "{attempts: 10, base_delay_s: 1.0, max_delay_s: 8.0, jitter: 0.0}"  # 55 s of waits
    campaign = _stac_campaign(tiny_campaign, tmp_path / "campaign", stac.proxy.url, retries)
    env = _env(prefect_api, tmp_path / "home")
    env["AUTOSEG_CACHE_DIR"] = str(tmp_path / "layers")
    ref = tmp_path / "ref"
    res = subprocess.run(autoseg_command(campaign, ref), env=env, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    assert stac.proxy.stats.forwarded >= 2 and not stac.proxy.stats.injected  # it went through
    _fresh_caches(env)  # the faulty run fetches everything again

    stac.proxy.burst(2, 503, match="/collections/")
    stac.proxy.burst(2, 429, retry_after=1, match="/search")
    stac.proxy.outage_at(3, 30.0, match="/search")  # the API dies under the 3rd search
    stac.stack.cogs.fail_next(3, 503, match=r"\.tif")
    out = tmp_path / "out"
    t0 = time.monotonic()
    res = subprocess.run(
        autoseg_command(campaign, out, "--verbose"), env=env, capture_output=True, text=True
    )
    elapsed = time.monotonic() - t0
    text = res.stdout + res.stderr
    assert res.returncode == 0, text
    stats = stac.proxy.stats
    assert stats.injected == {503: 2, 429: 2} and stats.died_under_request == 1
    assert sum(c == 503 for *_, c in stac.stack.cogs.requests()) == 3
    retried = re.findall(
        r"(collection request|STAC search|CRS of item|read window)[^\n]* retry (\d+)/\d+ in "
        r"([\d.]+) s",
        text,
    )
    assert elapsed > 30.0 and len(retried) >= 4 + 1 + 3, text
    task_retries = text.count(" will start ")  # Prefect's task retries (the second layer)
    assert differences(output_digest(ref), output_digest(out)) == NOTHING
    per_call = {}
    for what, attempt, _ in retried:
        per_call[what] = max(per_call.get(what, 0), int(attempt))
    waited = sum(float(w) for *_, w in retried)
    print(f"\nFIGURES STAC faults: {len(retried)} retries ({per_call} most per call), "
          f"{waited:.1f} s of back-off, run {elapsed:.1f} s; proxy forwarded {stats.forwarded}, "
          f"injected {stats.injected}, died under {stats.died_under_request} request; "
          f"{task_retries} task retries")  # fmt: skip


def test_stac_down_for_good_fails_in_one_line_after_the_retry_budget(
    stac, prefect_api, tiny_campaign, tmp_path
):
    """The API does not come back: one error line naming the collection and the attempts."""
    retries = "{attempts: 2, base_delay_s: 0.1}"
    campaign = _stac_campaign(tiny_campaign, tmp_path / "campaign", stac.proxy.url, retries)
    env = _env(prefect_api, tmp_path / "home")
    env["AUTOSEG_CACHE_DIR"] = str(tmp_path / "layers")
    stac.proxy.outage(600.0)
    out = tmp_path / "out"
    t0 = time.monotonic()
    try:
        res = subprocess.run(
            autoseg_command(campaign, out), env=env, capture_output=True, text=True
        )
    finally:
        stac.proxy.end_outage()
    elapsed = time.monotonic() - t0
    text = res.stdout + res.stderr
    assert res.returncode == 2, text
    errors = [ln for ln in (x.split("\r")[-1] for x in text.splitlines()) if "error:" in ln[:7]]
    assert len(errors) == 1 and "Traceback" not in text, text
    assert errors[0].startswith("error: collection request"), errors[0]
    assert "io-lulc-annual-v02" in errors[0] and "still failing after 2 attempts" in errors[0]
    assert not (out / "t01_along_river").exists()
    print(f"\nFIGURES STAC down: exit 2 after {elapsed:.1f} s: {errors[0]}")
