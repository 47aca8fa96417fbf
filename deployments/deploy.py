"""Apply deployments/prefect.yaml to a Prefect server: the work pool, then every deployment.

Usage (from anywhere; the Prefect API is ``$PREFECT_API_URL``)::

    .venv/bin/python -m autoseg_deployments.deploy                 # pool + all deployments
    .venv/bin/python -m autoseg_deployments.deploy --only campaign # one of them
    .venv/bin/python -m autoseg_deployments.deploy --print         # the resolved configuration

The folder ``deployments/`` is installed as the package ``autoseg_deployments`` (its YAML and
JSON travel as package data), so an installed wheel deploys exactly what the repository does.

``prefect.yaml`` is the single description of the deployments (``prefect deploy --all
--prefect-file deployments/prefect.yaml`` reads the same file); this script fills in defaults for
its ``{{ $VAR }}`` placeholders, creates or updates the process work pool from
``work-pool.json``, and deploys each flow by its module entrypoint (``autoseg_flows.campaign.
campaign_flow``: the worker imports the installed package; runs start in ``AUTOSEG_WORKDIR``),
exposing the flows' typed, documented parameters to the UI's Run form.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import yaml

from autoseg import settings

if TYPE_CHECKING:
    from prefect import Flow
    from prefect.schedules import Schedule

HERE = Path(__file__).resolve().parent
PREFECT_YAML = HERE / "prefect.yaml"
WORK_POOL_JSON = HERE / "work-pool.json"


def defaults(env: Mapping[str, str]) -> dict[str, str]:
    """The placeholders' values: the environment, with autoseg's defaults for what is unset.

    The defaults come from :func:`autoseg.settings.deployment_values`.
    """
    return settings.deployment_values(env)


PLACEHOLDER = re.compile(r"\{\{\s*\$(\w+)\s*\}\}")


def fill(template: Any, values: Mapping[str, str]) -> Any:
    """Replace ``{{ $VAR }}`` in every string of a YAML document (unknown ones are left)."""
    if isinstance(template, str):
        return PLACEHOLDER.sub(lambda m: values.get(m.group(1), m.group(0)), template)
    if isinstance(template, dict):
        return {k: fill(v, values) for k, v in template.items()}
    if isinstance(template, list):
        return [fill(v, values) for v in template]
    return template


def load_config(path: Path = PREFECT_YAML, env: Mapping[str, str] | None = None) -> dict[str, Any]:
    """``prefect.yaml`` with its ``{{ $VAR }}`` placeholders filled in.

    Raises:
        ValueError: a placeholder has no value, or a deployment lacks a name / entrypoint.
    """
    raw = yaml.safe_load(Path(path).read_text())
    config = fill(raw, defaults(os.environ if env is None else env))
    text = json.dumps(config)
    if "{{" in text:
        start = text.index("{{")
        raise ValueError(
            f"{path}: placeholder {text[start : text.index('}}', start) + 2]} has no value; "
            "set that environment variable"
        )
    for i, d in enumerate(config.get("deployments") or []):
        for key in ("name", "entrypoint"):
            if not d.get(key):
                raise ValueError(f"{path}: deployment #{i + 1} has no `{key}`")
    return config


def schedules(deployment: Mapping[str, Any]) -> list[Schedule]:
    """The deployment's ``schedules:`` entries as Prefect schedules (cron, interval or rrule)."""
    from prefect.schedules import Cron, Interval, RRule

    out: list[Schedule] = []
    for s in deployment.get("schedules") or []:
        common = {
            "timezone": s.get("timezone"),
            "active": s.get("active", True),
            "parameters": s.get("parameters") or {},
        }
        if "cron" in s:
            out.append(Cron(s["cron"], **common))
        elif "interval" in s:
            out.append(Interval(float(s["interval"]), **common))
        elif "rrule" in s:
            out.append(RRule(s["rrule"], **common))
        else:
            raise ValueError(
                f"deployment {deployment['name']}: a schedule needs cron, interval or rrule: {s}"
            )
    return out


def ensure_work_pool(name: str, template: Path = WORK_POOL_JSON) -> None:
    """Create the process work pool ``name`` from ``template``, or update its job template."""
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.actions import WorkPoolCreate, WorkPoolUpdate
    from prefect.exceptions import ObjectAlreadyExists

    base = json.loads(Path(template).read_text())
    with get_client(sync_client=True) as client:
        try:
            client.create_work_pool(
                WorkPoolCreate(
                    name=name,
                    type="process",
                    base_job_template=base,
                    description="autoseg: flow runs as local processes",
                )
            )
        except ObjectAlreadyExists:
            client.update_work_pool(name, WorkPoolUpdate(base_job_template=base))


def deploy(config: Mapping[str, Any], only: list[str] | None = None) -> dict[str, str]:
    """Deploy ``config``'s deployments (all, or those named in ``only``); returns name -> id."""
    from prefect import Flow

    workdir = Path(
        config["pull"][0]["prefect.deployments.steps.set_working_directory"]["directory"]
    )
    workdir.mkdir(parents=True, exist_ok=True)
    ids: dict[str, str] = {}
    wanted = [d for d in config["deployments"] if not only or d["name"] in only]
    if only and len(wanted) != len(only):
        known = [d["name"] for d in config["deployments"]]
        raise ValueError(
            f"unknown deployment(s) {sorted(set(only) - set(known))}; prefect.yaml has {known}"
        )
    for pool in sorted({d["work_pool"]["name"] for d in wanted}):
        ensure_work_pool(pool)
    for d in wanted:
        # from_source is sync-compatible: called outside an event loop it returns the Flow
        flow = cast(
            "Flow[..., Any]", Flow.from_source(source=str(workdir), entrypoint=d["entrypoint"])
        )
        pool = d["work_pool"]
        ids[d["name"]] = str(
            flow.deploy(
                name=d["name"],
                work_pool_name=pool["name"],
                work_queue_name=pool.get("work_queue_name"),
                job_variables=pool.get("job_variables") or None,
                parameters=d.get("parameters") or None,
                schedules=schedules(d),
                concurrency_limit=d.get("concurrency_limit"),
                description=d.get("description"),
                tags=d.get("tags"),
                version=d.get("version"),
                enforce_parameter_schema=d.get("enforce_parameter_schema", True),
                build=False,
                push=False,
                print_next_steps=False,
            )
        )
    return ids


def main(argv: list[str] | None = None) -> int:
    """Command line: deploy, or print the resolved configuration."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", action="append", help="deploy only this deployment (repeatable)")
    parser.add_argument(
        "--print", action="store_true", help="print the resolved configuration and exit"
    )
    args = parser.parse_args(argv)
    try:
        config = load_config()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.print:
        print(yaml.safe_dump(config, sort_keys=False))
        return 0
    if not os.environ.get("PREFECT_API_URL"):
        from prefect.settings import PREFECT_API_URL

        if not PREFECT_API_URL.value():
            print(
                "error: PREFECT_API_URL is not set; point it at the Prefect server "
                "(e.g. http://127.0.0.1:4200/api, what `autoseg serve` starts)",
                file=sys.stderr,
            )
            return 2
    for name, dep_id in deploy(config, args.only).items():
        print(f"deployed {name}: {dep_id}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
