# The stage graph: prepare -> pretrain -> fit_head -> evaluate -> aggregate -> report, one `vkt` command each.
# Matrix stages run once per entry of params.yaml (environments, pretrain.runs, policies); every stage lists only
# the params it reads. `dvc repro` runs what is out of date; `dvc metrics show` and `dvc plots show` read the results.
stages:
  prepare:
    foreach: ${environments}
    do:
      cmd: vkt prepare ${key}
      deps:
        - packages/envs/src/vkt_envs
      params:
        - seed
        - samples.n_points
        - environments.${key}
      outs:
        - data/${key}

  pretrain:
    foreach: ${pretrain.runs}
    do:
      cmd: vkt pretrain ${key}
      deps:  # every environment's data: a run reads those its params.yaml entry names
        - data/aloha
        - data/metaworld
        - data/calvin
        - data/kuka
        - packages/data/src/vkt_data
        - packages/model/src/vkt_model
        - packages/train/src/vkt_train
      params:
        - seed
        - samples
        - augment
        - model
        - pretrain.train
        - pretrain.runs.${key}
      outs:
        - runs/pretrain/${key}

  fit_head:
    foreach: ${policies}
    do:
      cmd: vkt fit-head ${key}
      deps:
        - runs/pretrain/${item.backbone}
        - data/${item.env}
        - packages/data/src/vkt_data
        - packages/heads/src/vkt_heads
      params:
        - seed
        - samples
        - heads.train
        - policies.${key}
      outs:
        - runs/policies/${key}

  evaluate:
    foreach: ${policies}
    do:
      cmd: vkt evaluate ${key}
      deps:
        - runs/policies/${key}
        - packages/envs/src/vkt_envs
      params:
        - execution
        - environments.${item.env}
      outs:
        - results/eval/${key}

  fit_image_free:  # the no-vision reference: joints + instruction -> actions, per environment
    foreach: ${environments}
    do:
      cmd: vkt fit-image-free ${key}
      deps:
        - data/${key}
        - packages/data/src/vkt_data
        - packages/heads/src/vkt_heads
      params:
        - seed
        - samples.horizon
        - image_free
      outs:
        - runs/policies/image_free-${key}

  evaluate_image_free:
    foreach: ${environments}
    do:
      cmd: vkt evaluate image_free-${key}
      deps:
        - runs/policies/image_free-${key}
        - packages/envs/src/vkt_envs
      params:
        - execution
        - environments.${key}
      outs:
        - results/eval/image_free-${key}

  openx_prepare:  # the Open-X stand-ins: recorded videos annotated with 2D keypoints, read back by the importer
    foreach: ${openx.datasets}
    do:
      cmd: vkt openx-prepare ${key}
      deps:
        - data/${item.source}
        - packages/data/src/vkt_data/importers/keypoints.py
      params:
        - seed
        - samples.n_points
        - openx.datasets.${key}
        - openx.videos
        - openx.validation_videos
        - openx.frame_stride
        - openx.annotation_noise
      outs:
        - data/openx/${key}

  openx_pretrain:  # one VKT on every stand-in's keypoint chains
    cmd: vkt openx-pretrain
    deps:
      - data/openx
      - packages/model/src/vkt_model
      - packages/train/src/vkt_train
    params:
      - seed
      - samples
      - augment
      - model
      - openx.datasets
      - openx.pretrain
    outs:
      - runs/openx/vkt

  openx_finetune:  # per stand-in: the whole network on actions, from VKT's weights and from scratch (BCT)
    foreach: ${openx.datasets}
    do:
      cmd: vkt openx-finetune ${key}
      deps:
        - runs/openx/vkt
        - data/openx/${key}
        - packages/heads/src/vkt_heads
      params:
        - seed
        - samples
        - augment
        - openx.finetune
      outs:
        - runs/openx/finetune/${key}
        - results/openx/${key}.json

  aggregate:
    cmd: vkt aggregate
    deps:
      - results/eval
      - runs/pretrain  # the loss column: each backbone's checkpoint.json
      - packages/train/src/vkt_train
    params:
      - policies
      - image_free
      - environments  # each one's eval_runs
    outs:
      - results/results.csv
    metrics:
      - results/metrics.json:
          cache: false

  report:
    cmd: vkt report
    deps:
      - results/results.csv
      - results/openx
      - runs/policies
      - packages/pipeline/src/vkt_pipeline
    params:
      - profile
      - policies  # which predicted-chain figures and head curves
      - pretrain.runs
      - pretrain.train.steps
      - openx.datasets
      - environments.metaworld.tasks  # Table A4's columns
    outs:
      - reports/tables
      - reports/figures
      - reports/SUMMARY.md

plots:
  - runs/pretrain/vkt_general/metrics.json:
      x: step
      y: chain
  - runs/pretrain/bct_general/metrics.json:
      x: step
      y: action_l1
  - runs/policies/vkt_specialized-calvin/metrics.json:
      x: step
      y: head_l1
