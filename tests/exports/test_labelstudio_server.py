"""Round trip through a real Label Studio server (the `label-studio` package in .venv-labelstudio).

The suite starts ``label-studio start`` on 127.0.0.1 with a temporary data folder, creates a
project with our labelling config through its REST API, imports the exported tasks (with their
brush pre-annotations), saves an annotation per task as an annotator would (the predictions, one
rectangle repainted), exports the project as JSON and imports that as ground truth. The
`label-studio` package pins its own dependencies, so it lives in a separate virtual environment
(``scripts/setup.sh`` creates it); without it the test is skipped, saying so.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from autoseg import classes
from autoseg.campaign import load_campaign
from autoseg.exports.labelstudio import decode_results, export_label_studio, import_label_studio
from autoseg.outputs import read_label_png

ROOT = Path(__file__).resolve().parents[2]
LS_VENV = ROOT / ".venv-labelstudio"
TOKEN = "autoseg0test0token0000000000000000000000"
CM6 = classes.scheme("cm6")

pytestmark = pytest.mark.slow


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(data: Path, doc_root: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("DJANGO", "VIRTUAL_ENV"))}
    env.update(
        LABEL_STUDIO_BASE_DATA_DIR=str(data),
        LABEL_STUDIO_LOCAL_FILES_SERVING_ENABLED="true",
        LABEL_STUDIO_LOCAL_FILES_DOCUMENT_ROOT=str(doc_root),
        LATEST_VERSION_CHECK="false",
        COLLECT_ANALYTICS="false",
        SENTRY_DSN="",
        FRONTEND_SENTRY_DSN="",
    )
    return env


class Server:
    """A Label Studio server on 127.0.0.1 and a tiny client of its REST API."""

    def __init__(self, url: str) -> None:
        self.url = url

    def call(self, method: str, path: str, body=None):  # noqa: ANN001, ANN201
        data = json.dumps(body).encode() if body is not None else None
        req = urllib.request.Request(self.url + path, data=data, method=method)
        req.add_header("Authorization", f"Token {TOKEN}")
        if data is not None:
            req.add_header("Content-Type", "application/json")
        with urllib.request.urlopen(req, timeout=60) as resp:
            raw = resp.read()
            kind = resp.headers.get("Content-Type", "")
        return json.loads(raw) if "json" in kind else raw


@pytest.fixture(scope="module")
def label_studio(tmp_path_factory):
    exe = LS_VENV / "bin" / "label-studio"
    if not exe.is_file():
        pytest.skip(f"no Label Studio server: {exe} is missing (scripts/setup.sh creates it)")
    root = tmp_path_factory.mktemp("label-studio")
    data, docs = root / "data", root / "docs"
    docs.mkdir()
    env = _env(data, docs)
    port = _free_port()
    log = open(root / "server.log", "wb")  # noqa: SIM115 (closed at teardown)
    cmd = [str(exe), "start", "--no-browser", "--host", "127.0.0.1", "--internal-host", "127.0.0.1"]
    cmd += ["--port", str(port), "--username", "annotator@example.com", "--password", "annotate1"]
    cmd += ["--user-token", TOKEN]
    proc = subprocess.Popen(
        cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )
    try:
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 300
        while True:
            try:
                with urllib.request.urlopen(url + "/health", timeout=5) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(
                    f"Label Studio did not start:\n{(root / 'server.log').read_text()[-3000:]}"
                )
            time.sleep(1)
        # Label Studio 1.23 turns the token set with --user-token (a "legacy" token) off by default
        manage = next((LS_VENV / "lib").glob("python3*/site-packages/label_studio/manage.py"))
        subprocess.run(
            [str(LS_VENV / "bin" / "python"), str(manage), "shell", "-c",
             "from jwt_auth.models import JWTSettings; "
             "JWTSettings.objects.update(legacy_api_tokens_enabled=True)"],
            env={**env, "DJANGO_SETTINGS_MODULE": "core.settings.label_studio"},
            check=True, capture_output=True, timeout=120,
        )  # fmt: skip
        yield Server(url), docs
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()


def test_round_trip_through_a_label_studio_server(
    label_studio, tiny_run, tiny_campaign, tmp_path, as_annotated
):
    server, docs = label_studio
    out, written = tiny_run
    dest = export_label_studio(out, docs / "ls")
    tasks = json.loads((dest / "tasks.json").read_text())
    project = server.call(
        "POST",
        "/api/projects",
        {"title": "autoseg round trip", "label_config": (dest / "labeling_config.xml").read_text()},
    )
    # Label Studio serves /data/local-files/ only under a local storage of the project
    server.call(
        "POST",
        "/api/storages/localfiles",
        {"project": project["id"], "title": "frames", "path": str(dest), "use_blob_urls": False},
    )
    imported = server.call("POST", f"/api/projects/{project['id']}/import", tasks)
    assert imported["task_count"] == 4 and imported["prediction_count"] == 4

    stored = server.call("GET", f"/api/tasks?project={project['id']}&page_size=100")
    stored = stored["tasks"] if isinstance(stored, dict) else stored
    assert len(stored) == 4
    # the image each task names is served by Label Studio and is our frame
    png = server.call("GET", stored[0]["data"]["image"])
    name = stored[0]["data"]["image"].split("?d=")[1]
    assert png == (docs / name).read_bytes()
    first = sorted(written)[0]
    changed = {first: (slice(40, 80), slice(60, 120), "water")}
    by_key = {f"{t['data']['autoseg_trajectory']}/{t['data']['autoseg_stem']}": t for t in stored}
    mine = {f"{t['data']['autoseg_trajectory']}/{t['data']['autoseg_stem']}": t for t in tasks}
    for key, task in by_key.items():
        preds = server.call("GET", f"/api/predictions?task={task['id']}")
        assert len(preds) == 1  # the server kept the pre-annotation's RLE intact
        assert np.array_equal(decode_results(preds[0]["result"], CM6), written[key])
        result = as_annotated([mine[key]], changed)[0]["annotations"][1]["result"]
        server.call("POST", f"/api/tasks/{task['id']}/annotations", {"result": result})

    export = server.call("GET", f"/api/projects/{project['id']}/export?exportType=JSON")
    assert len(export) == 4
    (tmp_path / "export.json").write_text(json.dumps(export))
    campaign = shutil.copytree(tiny_campaign, tmp_path / "campaign")
    paths = import_label_studio(tmp_path / "export.json", campaign, overwrite=True)
    assert len(paths) == 4
    camp = load_campaign(campaign)
    truth = {f"{t.id}/{f.stem}": f.label_path for t in camp.trajectories for f in t.frames}
    for key, labels in written.items():
        expected = labels.copy()
        if key in changed:
            rows, cols, name = changed[key]
            expected[rows, cols] = CM6.id_of(name)
        assert np.array_equal(read_label_png(truth[key]), expected)
