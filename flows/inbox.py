"""The inbox flow: on a schedule, start one campaign flow run per new or changed campaign.

Each scan (see :mod:`autoseg.inbox` for the rules) decides per folder of the inbox; for every
ready, valid, new or changed campaign it creates a flow run of the campaign deployment through
the Prefect API (``run_deployment(..., timeout=0)``: it returns as soon as the run is scheduled;
a worker runs it). The run carries an idempotency key made of the folder name and the manifest
hash, so even two overlapping scans cannot start a campaign version twice. Invalid campaigns are
listed in a markdown artifact with their errors and are not validated again until they change;
the scan that finds one ends **Failed** (its message names the campaigns), so it shows in the
runs list and can trigger a notification (a Prefect automation on failed ``campaign-inbox``
runs), instead of a Completed run with a note.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, cast

from prefect import State, flow, get_run_logger
from prefect.artifacts import create_markdown_artifact
from prefect.deployments import run_deployment
from prefect.states import Completed, Failed

if TYPE_CHECKING:
    from prefect.client.schemas.objects import FlowRun

from autoseg import inbox as lib
from autoseg.campaign import load_campaign
from autoseg.settings import cache_dir
from autoseg.storage import StorageError, is_remote
from autoseg.storage.campaigns import local_campaign
from autoseg_flows.parameters import ClassSet, Refiner

CAMPAIGN_DEPLOYMENT = "label-campaign/campaign"
INBOX_DEPLOYMENT = "campaign-inbox/inbox"


def validate_campaign(folder: Path | str) -> None:
    """Raise :class:`autoseg.config.CampaignError` when the campaign cannot be labelled.

    A bucket campaign (URL) is staged first (its small files; a store error is a ``ValueError``
    too: the campaign is recorded invalid with the one-line reason until it changes).
    """
    if isinstance(folder, str):
        try:
            folder = local_campaign(folder, cache_dir())
        except StorageError as exc:
            raise ValueError(str(exc)) from None
    camp = load_campaign(folder)
    if camp.frame_count == 0:
        raise ValueError(
            f"{folder}: none of its frames can be labelled (all skipped: see `autoseg validate`)"
        )


def report_markdown(inbox: str, decisions: list[lib.Decision], runs: dict[str, str]) -> str:
    """The scan as a markdown table (the flow run's artifact)."""
    lines = [
        f"### Inbox scan of `{inbox}`",
        "",
        "| campaign | action | manifest | detail |",
        "|---|---|---|---|",
    ]
    for d in decisions:
        detail = d.reason.replace("|", "\\|").replace("\n", "<br>")
        if d.name in runs:
            detail = f"flow run `{runs[d.name]}` ({d.reason})"
        lines.append(f"| {d.name} | **{d.action}** | {(d.key or '-')[:12]} | {detail} |")
    invalid = [d for d in decisions if d.action == "invalid"]
    if invalid:
        lines += [
            "",
            "#### Invalid campaigns (fix them; they are checked again once their manifest changes)",
        ]
        for d in invalid:
            lines += ["", f"**{d.name}**", "", "```", d.reason, "```"]
    if not decisions:
        lines.append("| (empty) | | | |")
    return "\n".join(lines)


@flow(name="campaign-inbox", flow_run_name="scan {inbox}")
def inbox_flow(
    inbox: str,
    out_root: str,
    refiner: Refiner = "auto",
    class_set: ClassSet = "cm6",
    deployment: str = CAMPAIGN_DEPLOYMENT,
    state_dir: str | None = None,
    max_attempts: int = 3,
) -> State:
    """Scan an inbox folder and start a campaign flow run for each new or changed campaign.

    Args:
        inbox: folder field campaigns are copied into (one sub-folder per campaign), or a
            bucket prefix (``az://container/inbox``, ``s3://...``: one prefix per campaign).
        out_root: outputs go to OUT_ROOT/<campaign>/<manifest hash[:12]> (a folder or a URL).
        refiner: refiner of the started campaign runs.
        class_set: class set of the started campaign runs.
        deployment: the campaign deployment, "flow name/deployment name".
        state_dir: where the ledger is kept (default INBOX/.autoseg-inbox).
        max_attempts: failed submissions of one campaign version before giving up on it.

    Returns:
        A Completed state, or Failed when this scan found a newly invalid campaign; its result
        is ``{"submitted": {campaign: flow run id}, "waiting": [...], "invalid": {campaign:
        error}, "known": [...], "gave_up": [...]}`` either way (valid campaigns are submitted
        before the scan fails).
    """
    logger = get_run_logger()
    inbox_dir, state = _inbox_and_state(inbox, state_dir)
    ledger = lib.Ledger.load(state / "ledger.json")
    decisions = lib.plan(inbox_dir, ledger, validate_campaign, max_attempts=max_attempts)
    ledger.save()
    runs: dict[str, str] = {}
    for d in decisions:
        if d.action != "submit":
            continue
        out = lib.output_folder(out_root if is_remote(out_root) else Path(out_root).resolve(), d)
        try:  # (sync-compatible: called outside an event loop it returns the FlowRun)
            run = cast(
                "FlowRun",
                run_deployment(
                    deployment,
                    parameters={
                        "campaign": d.path if isinstance(d.path, str) else str(d.path.resolve()),
                        "out": str(out),
                        "refiner": refiner,
                        "class_set": class_set,
                    },
                    timeout=0,
                    as_subflow=False,
                    idempotency_key=lib.idempotency_key(d),
                    tags=["inbox"],
                    # a submit decision is a ready folder: it has its manifest hash
                    flow_run_name=f"{d.name} | {refiner} | {class_set} | {(d.key or '')[:8]}",
                ),
            )
        except Exception as exc:  # the API refused: retried on the next scans, a few times
            lib.record_submit_failure(ledger, d, f"{type(exc).__name__}: {exc}", max_attempts)
            logger.error("could not start a campaign run for %s: %s", d.name, exc)
        else:
            lib.record_submitted(ledger, d, str(run.id))
            runs[d.name] = str(run.id)
            logger.info(
                "%s (%s): started flow run %s, outputs in %s", d.name, d.reason, run.id, out
            )
        ledger.save()
    for d in decisions:
        if d.action == "invalid":
            logger.warning("invalid campaign %s: %s", d.name, d.reason)
        elif d.action == "waiting":
            logger.info("%s not ready: %s", d.name, d.reason)
    create_markdown_artifact(
        markdown=report_markdown(str(inbox_dir), decisions, runs),
        key="autoseg-inbox",
        description="autoseg inbox scan",
    )

    def by(action: str) -> list[lib.Decision]:
        return [d for d in decisions if d.action == action]

    result = {
        "submitted": runs,
        "waiting": [d.name for d in by("waiting")],
        "invalid": {d.name: d.reason for d in by("invalid") + by("known-invalid")},
        "known": [d.name for d in by("known")],
        "gave_up": [d.name for d in by("gave-up")],
        "failed_submit": [d.name for d in by("submit") if d.name not in runs],
    }
    new_invalid = [d.name for d in by("invalid")]
    if new_invalid:
        return Failed(
            message=f"invalid campaign(s) in the inbox: {', '.join(new_invalid)} (the "
            "'autoseg-inbox' artifact has each error and its fix)",
            data=result,
        )
    return Completed(message=f"{len(runs)} campaign run(s) started", data=result)


def _inbox_and_state(inbox: str, state_dir: str | None) -> tuple[Path | str, Path]:
    """The inbox (a folder resolved, or a bucket URL) and its ledger's folder.

    A bucket inbox keeps its ledger locally: ``$AUTOSEG_CACHE_DIR/stores/inbox/<hash>``.
    """
    if is_remote(inbox):
        key = hashlib.sha256(inbox.rstrip("/").encode()).hexdigest()[:16]
        default = cache_dir() / "stores" / "inbox" / key
        return inbox.rstrip("/"), Path(state_dir).resolve() if state_dir else default
    folder = Path(inbox).resolve()
    return folder, Path(state_dir).resolve() if state_dir else folder / lib.STATE_DIR


def scan_if_changed(
    inbox: str, deployment: str = INBOX_DEPLOYMENT, state_dir: str | None = None
) -> str | None:
    """Start an inbox scan (a flow run of ``deployment``) only when it would act; its id or None.

    The check is :func:`autoseg.inbox.pending` (file stats against the ledger, no flow run).
    A started scan carries an idempotency key made of the ledger and the folders' file stats:
    checks repeated before a worker runs it find that same run instead of creating another.
    """
    inbox_dir, state = _inbox_and_state(inbox, state_dir)
    ledger_path = state / "ledger.json"
    reasons = lib.pending(inbox_dir, lib.Ledger.load(ledger_path))
    if not reasons:
        return None
    seen = {s.name: s.files for s in lib.scans(inbox_dir, state)}
    digest = hashlib.sha256(str(inbox_dir).encode())
    digest.update(ledger_path.read_bytes() if ledger_path.exists() else b"")
    digest.update(json.dumps(seen, sort_keys=True).encode())
    run = cast(
        "FlowRun",
        run_deployment(
            deployment,
            parameters={
                "inbox": str(inbox_dir),
                **({"state_dir": str(state)} if state_dir else {}),
            },
            timeout=0,
            as_subflow=False,
            idempotency_key=f"autoseg-inbox-scan:{digest.hexdigest()[:32]}",
            tags=["inbox"],
            flow_run_name=f"scan {str(inbox_dir).rstrip('/').rsplit('/', 1)[-1]}: "
            + "; ".join(reasons)[:120],
        ),
    )
    return str(run.id)


def watch_inbox(inbox: str, every_s: float = 120.0, deployment: str = INBOX_DEPLOYMENT) -> None:
    """Check the inbox every ``every_s`` seconds, starting a scan only when it would act.

    What ``autoseg serve`` runs (process ``inbox-watch``, log ``HOME/logs/inbox-watch.log``);
    a check that fails (API down, inbox missing) is printed and tried again next time.
    """
    while True:
        try:
            run_id = scan_if_changed(inbox, deployment)
        except Exception as exc:  # noqa: BLE001 (a watcher keeps watching; the log says why)
            print(f"inbox check failed: {type(exc).__name__}: {exc}", flush=True)
        else:
            if run_id:
                print(f"inbox changed: scan flow run {run_id}", flush=True)
        time.sleep(every_s)


if __name__ == "__main__":  # python -m autoseg_flows.inbox INBOX [EVERY_S]
    import sys

    watch_inbox(sys.argv[1], float(sys.argv[2]) if len(sys.argv) > 2 else 120.0)
