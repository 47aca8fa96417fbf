"""The whole pipeline on generated campaigns, through the real Prefect flow and MLflow."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from autoseg import classes
from autoseg.campaign import load_campaign
from autoseg.metrics import ConfusionAccumulator
from autoseg.outputs import read_label_png
from autoseg.pipeline import LabelSettings, camera_from_config, campaign_labeler, frame_poses
from autoseg.site import load_prepared_terrain, prepare_terrain

pytestmark = pytest.mark.slow

#: Projected CM-6 mIoU the generated campaigns must reach; the test below shows that a wrong
#: attitude convention (q read as NED->body instead of body->NED) falls far below it.
PROJECTED_FLOOR = 0.45


@pytest.fixture(scope="module")
def flow_result(prefect_harness, small_campaign, tmp_path_factory, monkeypatch_module):
    from autoseg_flows.campaign import campaign_flow

    home = tmp_path_factory.mktemp("home")
    monkeypatch_module.setenv("AUTOSEG_HOME", str(home))
    monkeypatch_module.delenv("MLFLOW_TRACKING_URI", raising=False)
    out = tmp_path_factory.mktemp("out")
    result = campaign_flow(
        str(small_campaign), str(out), refiner="slic", class_set="cm6", batch_size=4
    )
    return result, out, home


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def test_outputs_for_every_frame(flow_result, small_campaign):
    result, out, _ = flow_result
    camp = load_campaign(small_campaign)
    cm6 = classes.scheme("cm6")
    for traj in camp.trajectories:
        for frame in traj.frames:
            for sub in ("projected", "labels", "overlays"):
                assert (out / traj.id / sub / f"{frame.stem}.png").exists()
            labels = read_label_png(out / traj.id / "labels" / f"{frame.stem}.png")
            assert labels.shape == (camp.config.camera.height, camp.config.camera.width)
            assert set(np.unique(labels)) <= set(cm6.ids) | {255}
        metrics = json.loads((out / traj.id / "metrics.json").read_text())
        assert metrics["frames"]["done"] == len(traj.frames)
        assert (out / traj.id / "samples.png").exists() and (
            out / traj.id / "per_frame_miou.png"
        ).exists()
    for name in (
        "metrics.json",
        "run.json",
        "legend.png",
        "confusion_projected.png",
        "confusion_refined.png",
    ):
        assert (out / name).exists()
    assert result["frames"]["failed"] == 0


def test_metrics_are_consistent_and_above_the_floor(flow_result):
    result, out, _ = flow_result
    metrics = json.loads((out / "metrics.json").read_text())
    for kind in ("projected", "refined"):
        m = metrics[kind]
        assert set(m["trajectories"]) == set(result["trajectories"])
        per_traj = [t["miou"] for t in m["trajectories"].values()]
        assert m["trajectory_averaged_miou"] == pytest.approx(np.mean(per_traj))
        # dataset mIoU recomputed from the summed confusion matrix
        acc = ConfusionAccumulator(6, matrix=np.asarray(m["confusion_matrix"]))
        assert m["dataset_miou"] == pytest.approx(acc.mean_iou())
    assert metrics["projected"]["dataset_miou"] > PROJECTED_FLOOR
    assert metrics["refined"]["dataset_miou"] > PROJECTED_FLOOR


def test_mlflow_parent_and_nested_trajectory_runs(flow_result):
    from mlflow.tracking import MlflowClient

    result, _, home = flow_result
    client = MlflowClient(tracking_uri=f"sqlite:///{home / 'mlflow.db'}")
    parent = client.get_run(result["mlflow_run_id"])
    assert parent.info.status == "FINISHED"
    assert parent.data.metrics["mIoU/refined/cm6"] == pytest.approx(
        result["refined"]["dataset_miou"]
    )
    assert parent.data.metrics["mIoU/refined/cm6/trajectory_avg"] == pytest.approx(
        result["refined"]["trajectory_averaged_miou"]
    )
    assert parent.data.metrics["frames/done"] == result["frames"]["done"]
    assert parent.data.params["run.refiner"] == "slic" and "camera.fx" in parent.data.params
    # set up for review: model-development experiment, names starting with what differs, tags
    exp = client.get_experiment(parent.info.experiment_id)
    assert exp.tags["mlflow.experimentKind"] == "custom_model_development"
    assert parent.info.run_name.startswith("slic cm6 | ")
    assert parent.data.tags["autoseg.level"] == "campaign"
    assert parent.data.tags["autoseg.refiner"] == "slic"
    assert parent.data.tags["autoseg.class_set"] == "cm6"
    # artifacts beside the SQLite store, not ./mlruns of the current folder
    assert exp.artifact_location == (home / "mlartifacts" / exp.name).as_uri()
    children = client.search_runs(
        [parent.info.experiment_id],
        filter_string=f"tags.mlflow.parentRunId = '{parent.info.run_id}'",
    )
    assert sorted(c.info.run_name for c in children) == sorted(
        f"{tid} | slic cm6" for tid in result["trajectories"]
    )
    for child in children:
        tid = child.data.tags["autoseg.trajectory"]
        assert child.data.tags["autoseg.level"] == "trajectory"
        assert child.data.metrics["mIoU/refined/cm6"] == pytest.approx(
            result["trajectories"][tid]["refined"]["miou"]
        )
        assert "mIoU/projected/cm6" in child.data.metrics
        assert "IoU/refined/cm6/water" in child.data.metrics
    artifacts = {a.path for a in client.list_artifacts(parent.info.run_id)}
    assert {"metrics.json", "legend.png", "confusion_refined.png"} <= artifacts
    for tid in result["trajectories"]:  # sample strips per trajectory, not overwriting each other
        assert {a.path for a in client.list_artifacts(parent.info.run_id, tid)} >= {
            f"{tid}/samples.png"
        }


def test_rerun_reuses_finished_frames(flow_result, small_campaign):
    from autoseg_flows.campaign import campaign_flow

    result, out, _ = flow_result
    record = next(out.glob("*/records/*.json"))  # the per-frame records (layout.py)
    before = record.stat().st_mtime_ns
    again = campaign_flow(
        str(small_campaign), str(out), refiner="slic", class_set="cm6", track=False
    )
    assert record.stat().st_mtime_ns == before
    assert again["refined"]["dataset_miou"] == pytest.approx(result["refined"]["dataset_miou"])


def test_wrong_attitude_convention_cannot_reach_the_floor(small_campaign, tmp_path):
    """Reading q as NED->body (its conjugate) must ruin the projection: the floor means something."""
    camp = load_campaign(small_campaign)
    folder = prepare_terrain(camp, tmp_path / "cache")
    terrain, meta = load_prepared_terrain(folder)
    camera, mount = camera_from_config(camp.config)
    lut = camp.config.labels.lookup_table("cm6")
    scores = {}
    with campaign_labeler(
        camp, terrain, meta["landcover_scheme"], LabelSettings(refiner="none")
    ) as lab:
        for name, conj in (("right", False), ("wrong", True)):
            acc = ConfusionAccumulator(6)
            for traj in camp.trajectories:
                poses = frame_poses(camp, traj, traj.frames, terrain)
                for frame, pose in zip(traj.frames, poses, strict=True):
                    if conj:
                        pose = type(pose)(
                            pose.lat, pose.lon, pose.height, pose.q_ned_body * [1, -1, -1, -1]
                        )
                    projected, _ = lab.project(pose)
                    acc.update(projected, lut[read_label_png(frame.label_path)])
            scores[name] = acc.mean_iou()
    assert scores["right"] > PROJECTED_FLOOR
    assert scores["wrong"] < PROJECTED_FLOOR - 0.1


def test_cli_run_reports_and_survives_a_bad_frame(
    prefect_harness, tiny_campaign, tmp_path, monkeypatch
):
    from autoseg_app.cli import app

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    campaign = tmp_path / "campaign"
    shutil.copytree(tiny_campaign, campaign)
    traj = load_campaign(campaign).trajectories[0]
    traj.frames[1].path.write_bytes(b"this is not a PNG")
    out = tmp_path / "out"
    res = CliRunner().invoke(
        app,
        [
            "run",
            str(campaign),
            "--out",
            str(out),
            "--refiner",
            "felzenszwalb",
            "--class-set",
            "cm3",
            "--no-mlflow",
        ],
    )
    assert res.exit_code == 0, res.output
    assert "1 failed" in res.output and "refined mIoU (cm3)" in res.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["frames"]["failed"] == 1 and metrics["frames"]["done"] == len(traj.frames) - 1
    reason = metrics["failures"][traj.id][0]["reason"]
    assert traj.frames[1].stem in reason and str(traj.frames[1].path) in reason
    assert set(
        np.unique(read_label_png(out / traj.id / "labels" / f"{traj.frames[0].stem}.png"))
    ) <= {0, 1, 2, 255}


def test_cli_rerun_says_frames_were_reused_and_labels_carry_classes_json(
    prefect_harness, tiny_campaign, tmp_path, monkeypatch
):
    from autoseg_app.cli import app

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    out = tmp_path / "out"
    argv = ["run", str(tiny_campaign), "--out", str(out), "--refiner", "none", "--no-mlflow"]
    first = CliRunner().invoke(app, argv)
    assert first.exit_code == 0, first.output
    assert "4 frames: 4 labelled, 0 reused, 0 failed, 0 skipped" in first.output
    again = CliRunner().invoke(app, argv)
    assert again.exit_code == 0, again.output
    assert "4 frames: 0 labelled, 4 reused, 0 failed, 0 skipped" in again.output
    assert json.loads((out / "metrics.json").read_text())["frames"]["reused"] == 4
    [labels] = list(out.glob("*/labels"))
    table = json.loads((labels / "classes.json").read_text())
    cm6 = classes.scheme("cm6")
    assert table["scheme"] == "cm6"
    assert [(c["id"], c["name"]) for c in table["classes"]] == [
        *zip(cm6.ids, cm6.names, strict=True),
        (255, "ignore"),
    ]
    water = next(c for c in table["classes"] if c["name"] == "water")
    assert water["color"] == "#{:02x}{:02x}{:02x}".format(*cm6.colors[cm6.names.index("water")])
    used = set().union(*(np.unique(read_label_png(p)).tolist() for p in labels.glob("*.png")))
    assert used <= {c["id"] for c in table["classes"]}


def test_cli_user_error_inside_the_flow_is_one_line(prefect_harness, tiny_campaign, tmp_path):
    """Earth Engine without credentials fails inside the terrain task: one line, exit 2.

    A subprocess, so that what Prefect's log handlers write to stderr is seen too; --debug is
    the control (the same run shows the tracebacks). The two runs go at once, each with its own
    OUT and home (their time is mostly the processes' start-up: 5-6 s of CPU each).
    """
    import os
    import subprocess
    import sys
    from pathlib import Path

    import yaml
    from prefect.settings import PREFECT_API_URL

    campaign = tmp_path / "campaign"
    shutil.copytree(tiny_campaign, campaign)
    config = yaml.safe_load((campaign / "campaign.yaml").read_text())
    config["sources"]["landcover"] = {
        "provider": "earth-engine",
        "project": "no-such-project",
        "service_account_key": str(tmp_path / "missing-key.json"),
    }
    (campaign / "campaign.yaml").write_text(yaml.safe_dump(config))
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("EE_SERVICE_ACCOUNT_KEY", "GOOGLE_APPLICATION_CREDENTIALS", "EE_PROJECT")
    }
    env.update(
        PREFECT_API_URL=PREFECT_API_URL.value(),
        HOME=str(tmp_path),  # no stored ee / gcloud credentials
    )

    def start(name: str, *extra: str, **more_env: str) -> tuple[subprocess.Popen, Path, Path]:
        argv = ["run", str(campaign), "-o", str(tmp_path / f"out-{name}"), "--refiner", "none"]
        stdout, stderr = tmp_path / f"{name}.out", tmp_path / f"{name}.err"
        with stdout.open("w") as o, stderr.open("w") as e:
            proc = subprocess.Popen(
                [sys.executable, "-m", "autoseg", *extra, *argv, "--no-mlflow"],
                stdout=o,
                stderr=e,
                env={**env, "AUTOSEG_HOME": str(tmp_path / f"home-{name}"), **more_env},
            )
        return proc, stdout, stderr

    def finish(run: tuple[subprocess.Popen, Path, Path]) -> subprocess.CompletedProcess:
        proc, stdout, stderr = run
        code = proc.wait(timeout=300)
        return subprocess.CompletedProcess(proc.args, code, stdout.read_text(), stderr.read_text())

    # the control: with --debug, Prefect's own error records and the traceback show (typer's
    # plain traceback: its rich one costs 2 s of CPU more to draw, nothing this test reads)
    plain = start("plain")
    control = start("debug", "--debug", _TYPER_STANDARD_TRACEBACK="1")
    res, debug = finish(plain), finish(control)
    assert res.returncode == 2, res.stderr[-3000:]
    lines = (res.stdout + res.stderr).replace("\r", "\n").splitlines()
    errors = [line for line in lines if line.startswith("error: ")]
    assert len(errors) == 1 and "missing-key.json" in errors[0], res.stderr[-3000:]
    assert "Traceback" not in res.stderr and "Encountered exception" not in res.stderr
    assert debug.returncode == 1 and "Traceback" in debug.stderr, debug.stderr[-3000:]
    assert "Encountered exception during execution" in debug.stderr, debug.stderr[-3000:]
    assert "missing-key.json" in debug.stderr  # the same error


def test_cli_default_refiner_is_auto_and_says_what_it_chose(tiny_campaign, tmp_path, monkeypatch):
    from autoseg_app.cli import app

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    monkeypatch.delenv("AUTOSEG_SAM_CHECKPOINT", raising=False)
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["run", str(tiny_campaign), "--out", str(out), "--no-mlflow"])
    assert res.exit_code == 0, res.output
    assert "refiner: crf (no SAM checkpoint configured" in res.output
    run = json.loads((out / "run.json").read_text())
    assert run["settings"]["refiner"] == "crf"
    assert run["refiner_choice"]["requested"] == "auto" and run["refiner_choice"]["name"] == "crf"
    assert json.loads((out / "metrics.json").read_text())["refiner"] == "crf"
    bad = CliRunner().invoke(
        app,
        ["run", str(tiny_campaign), "--out", str(out), "--option", "checkpoint=/nowhere/sam.pth"],
    )
    assert bad.exit_code == 2 and "is not a file" in bad.output


def test_cli_rejects_an_invalid_campaign(tiny_campaign, tmp_path):
    from autoseg_app.cli import app

    campaign = tmp_path / "campaign"
    shutil.copytree(tiny_campaign, campaign)
    text = (campaign / "campaign.yaml").read_text().replace("fx:", "focal:")
    (campaign / "campaign.yaml").write_text(text)
    res = CliRunner().invoke(app, ["run", str(campaign), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "camera.fx: required key `fx` is missing" in res.output


def test_demo_labels_the_campaign_in_its_workdir_and_reports_both_mious(
    prefect_harness, tiny_campaign, tmp_path, monkeypatch
):
    """`autoseg demo` (the README's first command) end to end, on a campaign already in its
    workdir (the demo generates the full demo campaign only when none is there)."""
    from autoseg_app.cli import app

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    workdir = tmp_path / "demo"
    shutil.copytree(tiny_campaign, workdir / "campaign")
    res = CliRunner().invoke(app, ["demo", "--workdir", str(workdir), "--refiner", "none"])
    assert res.exit_code == 0, res.output
    assert "4 frames: 4 labelled, 0 reused, 0 failed, 0 skipped" in res.output
    metrics = json.loads((workdir / "out" / "metrics.json").read_text())
    assert metrics["frames"]["done"] == 4 and metrics["frames"]["reused"] == 0
    assert len(list((workdir / "out").glob("*/labels/*.png"))) == 4
