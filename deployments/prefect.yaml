# autoseg deployments: the campaign flow (run from the Prefect UI / REST API, or by the inbox),
# the experiment flow (docs/experiments.md) and the scheduled inbox flow. Apply with either
#   .venv/bin/python -m autoseg_deployments.deploy    (creates the work pool too; what `autoseg serve` does)
#   prefect --no-prompt deploy --all --prefect-file deployments/prefect.yaml   (from the repository root)
# `{{ $VAR }}` is read from the environment when deploying; deployments/deploy.py supplies defaults
# (AUTOSEG_WORKDIR = AUTOSEG_HOME, AUTOSEG_INBOX = $AUTOSEG_HOME/inbox, AUTOSEG_OUTPUTS =
# $AUTOSEG_HOME/outputs, AUTOSEG_POOL = autoseg, AUTOSEG_INBOX_CRON = "0 3 * * *").
# See docs/operations.md.
name: autoseg
prefect-version: 3.9.4

build: null
push: null

# Entrypoints are module paths: the worker imports the installed autoseg_flows package (the
# repository's flows/ in an editable install), so no source tree is pulled; runs start in
# AUTOSEG_WORKDIR (default AUTOSEG_HOME), against which relative campaign paths resolve.
pull:
  - prefect.deployments.steps.set_working_directory:
      directory: "{{ $AUTOSEG_WORKDIR }}"

deployments:
  - name: campaign
    entrypoint: autoseg_flows.campaign.campaign_flow
    description: >-
      Label a field campaign: project satellite land cover into every thermal frame, refine,
      evaluate against ground truth; outputs under `out`, metrics and plots in MLflow.
    version: "0.1.0"
    tags: [autoseg, campaign]
    parameters: {}
    enforce_parameter_schema: true
    concurrency_limit: 2
    work_pool:
      name: "{{ $AUTOSEG_POOL }}"
      work_queue_name: default
      job_variables: {}
    schedules: []

  - name: experiment
    entrypoint: autoseg_flows.experiment.experiment_flow
    description: >-
      Run one of the paper's experiments (pose-error, time-offset, refiner, resolution,
      elevation) on a campaign with
      ground truth: a fan-out over the grid's cells, a nested MLflow run per cell, and
      `out/<kind>/table.csv`, `table.md`, `plot.png` (docs/experiments.md).
    version: "0.1.0"
    tags: [autoseg, experiment]
    parameters: {}
    enforce_parameter_schema: true
    concurrency_limit: 1
    work_pool:
      name: "{{ $AUTOSEG_POOL }}"
      work_queue_name: default
      job_variables: {}
    schedules: []

  - name: train
    entrypoint: autoseg_flows.train.train_flow
    description: >-
      Train an EfficientViT-B0 thermal segmenter on a labelled campaign run's generated labels (or
      the ground truth), split by trajectory; curves, the best checkpoint and test mIoU per class
      set against the ground truth in MLflow (docs/training.md).
    version: "0.1.0"
    tags: [autoseg, train]
    parameters: {}
    enforce_parameter_schema: true
    concurrency_limit: 1
    work_pool:
      name: "{{ $AUTOSEG_POOL }}"
      work_queue_name: default
      job_variables: {}
    schedules: []

  - name: inbox
    entrypoint: autoseg_flows.inbox.inbox_flow
    description: >-
      Scan the campaign inbox; start one `label-campaign/campaign` run per new or changed campaign
      that is complete (all listed frames present and unchanged for two scans, or a READY marker).
    version: "0.1.0"
    tags: [autoseg, inbox]
    parameters:
      inbox: "{{ $AUTOSEG_INBOX }}"
      out_root: "{{ $AUTOSEG_OUTPUTS }}"
    enforce_parameter_schema: true
    concurrency_limit: 1
    work_pool:
      name: "{{ $AUTOSEG_POOL }}"
      work_queue_name: default
      job_variables: {}
    # a daily safety scan only: `autoseg serve`'s inbox-watch process (python -m autoseg_flows.inbox)
    # checks the inbox every 2 minutes and starts a scan run only when it changed
    schedules:
      - cron: "{{ $AUTOSEG_INBOX_CRON }}"
        timezone: UTC
        active: true
