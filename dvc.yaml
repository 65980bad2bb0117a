# The stage graph: prepare, import -> pretrain -> fit_head -> evaluate -> aggregate -> report, one `vkt` command each.
# Each command is `exec vkt ...`: DVC runs it through $SHELL -c (/bin/sh when SHELL is unset), and dash does not
# exec a lone command by itself; exec makes `vkt` DVC's own child, so it ends with a killed `dvc repro`.
# Matrix stages run once per entry of params.yaml (environments, pretrain.runs, policies); every stage lists only
# the params it reads. `dvc repro` runs what is out of date; `dvc metrics show` and `dvc plots show` read the results.
stages:
  prepare:
    foreach: ${environments}
    do:
      cmd: exec vkt prepare ${key}
      deps:
        - packages/core/src/vkt_core
        - packages/chain/src/vkt_chain
        - packages/data/src/vkt_data
        - packages/envs/src/vkt_envs
        - packages/pipeline/src/vkt_pipeline/__init__.py
        - packages/pipeline/src/vkt_pipeline/cli.py
        - packages/pipeline/src/vkt_pipeline/locks.py
        - packages/pipeline/src/vkt_pipeline/entries.py
        - packages/pipeline/src/vkt_pipeline/params.py
        - packages/pipeline/src/vkt_pipeline/replicates.py
        - packages/pipeline/src/vkt_pipeline/resolved.py
        - packages/pipeline/src/vkt_pipeline/validation.py
        - packages/pipeline/src/vkt_pipeline/profiles.py
        - packages/pipeline/src/vkt_pipeline/workspace.py
        - packages/pipeline/src/vkt_pipeline/stages/__init__.py
        - packages/pipeline/src/vkt_pipeline/persistence.py
        - packages/pipeline/src/vkt_pipeline/stages/prepare.py
      params:
        - seed
        - samples.n_points
        - environments.${key}
      outs:
        - data/${key}:
            persist: true  # DVC keeps it when it reruns the stage: the stage resumes or starts again (cli.py)
        - data/validation/${key}:  # the held-out demonstrations: nothing trains on them
            persist: true

  import:  # a real dataset (params.yaml imports; the default has none) -> data/imported/<name>, for pretraining
    foreach: ${imports}
    do:
      cmd: exec vkt import-dataset ${key}
      deps:
        - ${item.source}
        - packages/core/src/vkt_core
        - packages/chain/src/vkt_chain
        - packages/data/src/vkt_data
        - packages/envs/src/vkt_envs/__init__.py
        - packages/envs/src/vkt_envs/seeds.py
        - packages/pipeline/src/vkt_pipeline/__init__.py
        - packages/pipeline/src/vkt_pipeline/cli.py
        - packages/pipeline/src/vkt_pipeline/locks.py
        - packages/pipeline/src/vkt_pipeline/entries.py
        - packages/pipeline/src/vkt_pipeline/params.py
        - packages/pipeline/src/vkt_pipeline/replicates.py
        - packages/pipeline/src/vkt_pipeline/resolved.py
        - packages/pipeline/src/vkt_pipeline/validation.py
        - packages/pipeline/src/vkt_pipeline/profiles.py
        - packages/pipeline/src/vkt_pipeline/workspace.py
        - packages/pipeline/src/vkt_pipeline/stages/__init__.py
        - packages/pipeline/src/vkt_pipeline/persistence.py
        - packages/pipeline/src/vkt_pipeline/stages/imports.py
      params:
        - samples.n_points
        - imports.${key}
      outs:
        - data/imported/${key}:
            persist: true  # as prepare's

  pretrain:
    foreach: ${pretrain.runs}
    do:
      cmd: exec vkt pretrain ${key}
      deps:  # every environment's data and every import's: a run reads those its params.yaml entry names
        - data/aloha
        - data/metaworld
        - data/calvin
        - data/kuka
        - data/imported  # in the repository (its README, which .dvcignore leaves out), so it exists with no import
        - data/validation  # the held-out errors of its learning curve (nothing trains on them)
        - packages/core/src/vkt_core
        - packages/chain/src/vkt_chain
        - packages/data/src/vkt_data
        - packages/model/src/vkt_model
        - packages/train/src/vkt_train
        - packages/envs/src/vkt_envs/__init__.py
        - packages/envs/src/vkt_envs/seeds.py
        - packages/pipeline/src/vkt_pipeline/__init__.py
        - packages/pipeline/src/vkt_pipeline/cli.py
        - packages/pipeline/src/vkt_pipeline/locks.py
        - packages/pipeline/src/vkt_pipeline/entries.py
        - packages/pipeline/src/vkt_pipeline/params.py
        - packages/pipeline/src/vkt_pipeline/replicates.py
        - packages/pipeline/src/vkt_pipeline/resolved.py
        - packages/pipeline/src/vkt_pipeline/device.py
        - packages/pipeline/src/vkt_pipeline/validation.py
        - packages/pipeline/src/vkt_pipeline/profiles.py
        - packages/pipeline/src/vkt_pipeline/workspace.py
        - packages/pipeline/src/vkt_pipeline/stages/__init__.py
        - packages/pipeline/src/vkt_pipeline/metrics.py
        - packages/pipeline/src/vkt_pipeline/held_out.py
        - packages/pipeline/src/vkt_pipeline/stages/pretrain.py
      params:
        - seed
        - samples
        - model
        - environments.aloha.validation_steps  # its learning curve's held-out steps (as its data deps, all four)
        - environments.metaworld.validation_steps
        - environments.calvin.validation_steps
        - environments.kuka.validation_steps
        - pretrain.train
        - pretrain.augment
        - pretrain.mix_weights
        - pretrain.runs.${key}
      outs:
        - runs/pretrain/${key}:
            persist: true  # as prepare's: a killed run resumes from its checkpoints

  fit_head:
    foreach: ${policies}
    do:
      cmd: exec vkt fit-head ${key}
      deps:
        - runs/pretrain/${item.backbone}
        - data/${item.env}
        - data/validation/${item.env}  # the held-out errors of its learning curve
        - packages/core/src/vkt_core
        - packages/chain/src/vkt_chain
        - packages/data/src/vkt_data
        - packages/model/src/vkt_model
        - packages/train/src/vkt_train
        - packages/heads/src/vkt_heads
        - packages/baselines/src/vkt_baselines
        - packages/envs/src/vkt_envs/__init__.py
        - packages/envs/src/vkt_envs/seeds.py
        - packages/pipeline/src/vkt_pipeline/__init__.py
        - packages/pipeline/src/vkt_pipeline/cli.py
        - packages/pipeline/src/vkt_pipeline/locks.py
        - packages/pipeline/src/vkt_pipeline/entries.py
        - packages/pipeline/src/vkt_pipeline/params.py
        - packages/pipeline/src/vkt_pipeline/replicates.py
        - packages/pipeline/src/vkt_pipeline/resolved.py
        - packages/pipeline/src/vkt_pipeline/device.py
        - packages/pipeline/src/vkt_pipeline/validation.py
        - packages/pipeline/src/vkt_pipeline/profiles.py
        - packages/pipeline/src/vkt_pipeline/workspace.py
        - packages/pipeline/src/vkt_pipeline/stages/__init__.py
        - packages/pipeline/src/vkt_pipeline/policies.py
        - packages/pipeline/src/vkt_pipeline/metrics.py
        - packages/pipeline/src/vkt_pipeline/held_out.py
        - packages/pipeline/src/vkt_pipeline/stages/fit_head.py
        - packages/pipeline/src/vkt_pipeline/stages/pretrain.py
      params:
        - seed
        - samples
        - environments.${item.env}.validation_steps  # its learning curve's held-out steps
        - heads.train
        - pretrain.runs.${item.backbone}  # its forecast targets and chain
        - policies.${key}
      outs:
        - runs/policies/${key}:
            persist: true  # as prepare's

  evaluate:
    foreach: ${policies}
    do:
      cmd: exec vkt evaluate ${key}
      deps:
        - runs/policies/${key}
        - data/${item.env}  # its action normalisation, for the held-out action L1
        - data/validation/${item.env}  # the held-out errors' episodes
        - packages/core/src/vkt_core
        - packages/chain/src/vkt_chain
        - packages/data/src/vkt_data
        - packages/envs/src/vkt_envs
        - packages/model/src/vkt_model
        - packages/train/src/vkt_train
        - packages/heads/src/vkt_heads
        - packages/baselines/src/vkt_baselines
        - packages/pipeline/src/vkt_pipeline/__init__.py
        - packages/pipeline/src/vkt_pipeline/cli.py
        - packages/pipeline/src/vkt_pipeline/locks.py
        - packages/pipeline/src/vkt_pipeline/entries.py
        - packages/pipeline/src/vkt_pipeline/params.py
        - packages/pipeline/src/vkt_pipeline/replicates.py
        - packages/pipeline/src/vkt_pipeline/resolved.py
        - packages/pipeline/src/vkt_pipeline/device.py
        - packages/pipeline/src/vkt_pipeline/validation.py
        - packages/pipeline/src/vkt_pipeline/profiles.py
        - packages/pipeline/src/vkt_pipeline/workspace.py
        - packages/pipeline/src/vkt_pipeline/stages/__init__.py
        - packages/pipeline/src/vkt_pipeline/policies.py
        - packages/pipeline/src/vkt_pipeline/persistence.py
        - packages/pipeline/src/vkt_pipeline/metrics.py
        - packages/pipeline/src/vkt_pipeline/held_out.py
        - packages/pipeline/src/vkt_pipeline/held_out_policies.py
        - packages/pipeline/src/vkt_pipeline/stages/evaluate.py
      params:
        - execution
        - samples  # the held-out samples' layout
        - environments.${item.env}
        - pretrain.runs.${item.backbone}  # its forecast targets and chain
        - policies.${key}  # its eval_repeats
      outs:
        - results/eval/${key}:
            persist: true  # as prepare's: a killed evaluation keeps its finished runs

  fit_image_free:  # the no-vision reference: joints + instruction -> actions, per environment
    foreach: ${environments}
    do:
      cmd: exec vkt fit-image-free ${key}
      deps:
        - data/${key}
        - packages/core/src/vkt_core
        - packages/chain/src/vkt_chain
        - packages/data/src/vkt_data
        - packages/model/src/vkt_model
        - packages/train/src/vkt_train
        - packages/heads/src/vkt_heads
        - packages/baselines/src/vkt_baselines
        - packages/envs/src/vkt_envs/__init__.py
        - packages/envs/src/vkt_envs/seeds.py
        - packages/pipeline/src/vkt_pipeline/__init__.py
        - packages/pipeline/src/vkt_pipeline/cli.py
        - packages/pipeline/src/vkt_pipeline/locks.py
        - packages/pipeline/src/vkt_pipeline/entries.py
        - packages/pipeline/src/vkt_pipeline/params.py
        - packages/pipeline/src/vkt_pipeline/replicates.py
        - packages/pipeline/src/vkt_pipeline/resolved.py
        - packages/pipeline/src/vkt_pipeline/device.py
        - packages/pipeline/src/vkt_pipeline/validation.py
        - packages/pipeline/src/vkt_pipeline/profiles.py
        - packages/pipeline/src/vkt_pipeline/workspace.py
        - packages/pipeline/src/vkt_pipeline/stages/__init__.py
        - packages/pipeline/src/vkt_pipeline/policies.py
        - packages/pipeline/src/vkt_pipeline/metrics.py
        - packages/pipeline/src/vkt_pipeline/held_out.py  # stages/pretrain.py's learning curve
        - packages/pipeline/src/vkt_pipeline/stages/pretrain.py  # train_config, resumable_training
        - packages/pipeline/src/vkt_pipeline/stages/image_free.py
      params:
        - seed
        - samples.horizon
        - image_free
      outs:
        - runs/policies/image_free-${key}

  evaluate_image_free:
    foreach: ${environments}
    do:
      cmd: exec vkt evaluate image_free-${key}
      deps:
        - runs/policies/image_free-${key}
        - data/${key}  # its action normalisation, for the held-out action L1
        - data/validation/${key}  # the held-out errors' episodes
        - packages/core/src/vkt_core
        - packages/chain/src/vkt_chain
        - packages/data/src/vkt_data
        - packages/envs/src/vkt_envs
        - packages/model/src/vkt_model
        - packages/train/src/vkt_train
        - packages/heads/src/vkt_heads
        - packages/baselines/src/vkt_baselines
        - packages/pipeline/src/vkt_pipeline/__init__.py
        - packages/pipeline/src/vkt_pipeline/cli.py
        - packages/pipeline/src/vkt_pipeline/locks.py
        - packages/pipeline/src/vkt_pipeline/entries.py
        - packages/pipeline/src/vkt_pipeline/params.py
        - packages/pipeline/src/vkt_pipeline/replicates.py
        - packages/pipeline/src/vkt_pipeline/resolved.py
        - packages/pipeline/src/vkt_pipeline/device.py
        - packages/pipeline/src/vkt_pipeline/validation.py
        - packages/pipeline/src/vkt_pipeline/profiles.py
        - packages/pipeline/src/vkt_pipeline/workspace.py
        - packages/pipeline/src/vkt_pipeline/stages/__init__.py
        - packages/pipeline/src/vkt_pipeline/policies.py
        - packages/pipeline/src/vkt_pipeline/persistence.py
        - packages/pipeline/src/vkt_pipeline/metrics.py
        - packages/pipeline/src/vkt_pipeline/held_out.py
        - packages/pipeline/src/vkt_pipeline/held_out_policies.py
        - packages/pipeline/src/vkt_pipeline/stages/evaluate.py
      params:
        - execution
        - environments.${key}
      outs:
        - results/eval/image_free-${key}:
            persist: true  # as prepare's

  openx_prepare:  # the Open-X stand-ins: recorded videos annotated with 2D keypoints, read back by the importer
    foreach: ${openx.datasets}
    do:
      cmd: exec vkt openx-prepare ${key}
      deps:
        - data/${item.source}
        - packages/core/src/vkt_core
        - packages/chain/src/vkt_chain
        - packages/data/src/vkt_data
        - packages/model/src/vkt_model
        - packages/train/src/vkt_train
        - packages/heads/src/vkt_heads
        - packages/baselines/src/vkt_baselines
        - packages/envs/src/vkt_envs/__init__.py
        - packages/envs/src/vkt_envs/seeds.py
        - packages/pipeline/src/vkt_pipeline/__init__.py
        - packages/pipeline/src/vkt_pipeline/cli.py
        - packages/pipeline/src/vkt_pipeline/entries.py
        - packages/pipeline/src/vkt_pipeline/params.py
        - packages/pipeline/src/vkt_pipeline/replicates.py
        - packages/pipeline/src/vkt_pipeline/resolved.py
        - packages/pipeline/src/vkt_pipeline/device.py
        - packages/pipeline/src/vkt_pipeline/validation.py
        - packages/pipeline/src/vkt_pipeline/profiles.py
        - packages/pipeline/src/vkt_pipeline/workspace.py
        - packages/pipeline/src/vkt_pipeline/stages/__init__.py
        - packages/pipeline/src/vkt_pipeline/policies.py
        - packages/pipeline/src/vkt_pipeline/metrics.py
        - packages/pipeline/src/vkt_pipeline/held_out.py  # stages/pretrain.py's learning curve
        - packages/pipeline/src/vkt_pipeline/stages/openx.py
        - packages/pipeline/src/vkt_pipeline/stages/pretrain.py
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
    cmd: exec vkt openx-pretrain
    deps:
      - data/openx
      - packages/core/src/vkt_core
      - packages/chain/src/vkt_chain
      - packages/data/src/vkt_data
      - packages/model/src/vkt_model
      - packages/train/src/vkt_train
      - packages/heads/src/vkt_heads
      - packages/baselines/src/vkt_baselines
      - packages/envs/src/vkt_envs/__init__.py
      - packages/envs/src/vkt_envs/seeds.py
      - packages/pipeline/src/vkt_pipeline/__init__.py
      - packages/pipeline/src/vkt_pipeline/cli.py
      - packages/pipeline/src/vkt_pipeline/entries.py
      - packages/pipeline/src/vkt_pipeline/params.py
      - packages/pipeline/src/vkt_pipeline/replicates.py
      - packages/pipeline/src/vkt_pipeline/resolved.py
      - packages/pipeline/src/vkt_pipeline/device.py
      - packages/pipeline/src/vkt_pipeline/validation.py
      - packages/pipeline/src/vkt_pipeline/profiles.py
      - packages/pipeline/src/vkt_pipeline/workspace.py
      - packages/pipeline/src/vkt_pipeline/stages/__init__.py
      - packages/pipeline/src/vkt_pipeline/policies.py
      - packages/pipeline/src/vkt_pipeline/metrics.py
      - packages/pipeline/src/vkt_pipeline/held_out.py  # stages/pretrain.py's learning curve
      - packages/pipeline/src/vkt_pipeline/stages/openx.py
      - packages/pipeline/src/vkt_pipeline/stages/pretrain.py
    params:
      - seed
      - samples
      - model
      - pretrain.augment  # each stand-in is augmented as its source environment
      - openx.datasets
      - openx.pretrain
    outs:
      - runs/openx/vkt

  openx_finetune:  # per stand-in: the whole network on actions, from VKT's weights and from scratch
    foreach: ${openx.datasets}
    do:
      cmd: exec vkt openx-finetune ${key}
      deps:
        - runs/openx/vkt
        - data/openx/${key}
        - packages/core/src/vkt_core
        - packages/chain/src/vkt_chain
        - packages/data/src/vkt_data
        - packages/model/src/vkt_model
        - packages/train/src/vkt_train
        - packages/heads/src/vkt_heads
        - packages/baselines/src/vkt_baselines
        - packages/envs/src/vkt_envs/__init__.py
        - packages/envs/src/vkt_envs/seeds.py
        - packages/pipeline/src/vkt_pipeline/__init__.py
        - packages/pipeline/src/vkt_pipeline/cli.py
        - packages/pipeline/src/vkt_pipeline/entries.py
        - packages/pipeline/src/vkt_pipeline/params.py
        - packages/pipeline/src/vkt_pipeline/replicates.py
        - packages/pipeline/src/vkt_pipeline/resolved.py
        - packages/pipeline/src/vkt_pipeline/device.py
        - packages/pipeline/src/vkt_pipeline/validation.py
        - packages/pipeline/src/vkt_pipeline/profiles.py
        - packages/pipeline/src/vkt_pipeline/workspace.py
        - packages/pipeline/src/vkt_pipeline/stages/__init__.py
        - packages/pipeline/src/vkt_pipeline/policies.py
        - packages/pipeline/src/vkt_pipeline/metrics.py
        - packages/pipeline/src/vkt_pipeline/held_out.py  # stages/pretrain.py's learning curve
        - packages/pipeline/src/vkt_pipeline/stages/openx.py
        - packages/pipeline/src/vkt_pipeline/stages/pretrain.py
      params:
        - seed
        - samples
        - pretrain.augment
        - openx.finetune
      outs:
        - runs/openx/finetune/${key}
        - results/openx/${key}.json

  aggregate:
    cmd: exec vkt aggregate
    deps:
      - results/eval
      - runs/pretrain  # the loss column: each backbone's checkpoint.json
      - packages/core/src/vkt_core
      - packages/chain/src/vkt_chain
      - packages/data/src/vkt_data
      - packages/train/src/vkt_train
      - packages/envs/src/vkt_envs/__init__.py
      - packages/envs/src/vkt_envs/seeds.py
      - packages/pipeline/src/vkt_pipeline/__init__.py
      - packages/pipeline/src/vkt_pipeline/cli.py
      - packages/pipeline/src/vkt_pipeline/entries.py
      - packages/pipeline/src/vkt_pipeline/params.py
      - packages/pipeline/src/vkt_pipeline/replicates.py
      - packages/pipeline/src/vkt_pipeline/resolved.py
      - packages/pipeline/src/vkt_pipeline/validation.py
      - packages/pipeline/src/vkt_pipeline/profiles.py
      - packages/pipeline/src/vkt_pipeline/workspace.py
      - packages/pipeline/src/vkt_pipeline/stages/__init__.py
      - packages/pipeline/src/vkt_pipeline/metrics.py
      - packages/pipeline/src/vkt_pipeline/stages/aggregate.py
    params:
      - policies
      - image_free
      - environments  # each one's eval_repeats (a policy's own in policies)
    outs:
      - results/results.csv
      - results/episodes.csv
    metrics:
      - results/metrics.json:
          cache: false

  report:
    cmd: exec vkt report
    deps:
      - results/results.csv
      - results/episodes.csv
      - results/openx
      - runs/policies
      - packages/core/src/vkt_core
      - packages/chain/src/vkt_chain
      - packages/data/src/vkt_data
      - packages/model/src/vkt_model
      - packages/train/src/vkt_train
      - packages/heads/src/vkt_heads
      - packages/baselines/src/vkt_baselines
      - packages/envs/src/vkt_envs/__init__.py
      - packages/envs/src/vkt_envs/seeds.py
      - packages/pipeline/src/vkt_pipeline/__init__.py
      - packages/pipeline/src/vkt_pipeline/cli.py
      - packages/pipeline/src/vkt_pipeline/entries.py
      - packages/pipeline/src/vkt_pipeline/params.py
      - packages/pipeline/src/vkt_pipeline/replicates.py
      - packages/pipeline/src/vkt_pipeline/resolved.py
      - packages/pipeline/src/vkt_pipeline/validation.py
      - packages/pipeline/src/vkt_pipeline/profiles.py
      - packages/pipeline/src/vkt_pipeline/workspace.py
      - packages/pipeline/src/vkt_pipeline/stages/__init__.py
      - packages/pipeline/src/vkt_pipeline/figures.py
      - packages/pipeline/src/vkt_pipeline/latex.py
      - packages/pipeline/src/vkt_pipeline/metrics.py
      - packages/pipeline/src/vkt_pipeline/offline.py
      - packages/pipeline/src/vkt_pipeline/paper_results.yaml
      - packages/pipeline/src/vkt_pipeline/policies.py
      - packages/pipeline/src/vkt_pipeline/statistics.py
      - packages/pipeline/src/vkt_pipeline/summary.py
      - packages/pipeline/src/vkt_pipeline/results_csv.py
      - packages/pipeline/src/vkt_pipeline/tables.py
      - packages/pipeline/src/vkt_pipeline/stages/report.py
    params:
      - profile
      - samples.horizon  # the held-out chain EMD's forecast steps
      - policies  # which predicted-chain figures and head curves
      - pretrain.runs
      - pretrain.train.steps
      - openx.datasets
      - environments.metaworld.tasks  # Table A4's columns
    outs:
      - reports/tables
      - reports/figures
      - reports/SUMMARY.md

plots:  # training loss and, at each checkpoint, held-out error (docs/results.md); report draws every run's
  - runs/pretrain/vkt_general/metrics.json:
      x: step
      y: [chain, held_out_chain_emd_aloha, held_out_chain_emd_metaworld, held_out_chain_emd_calvin]
  - runs/pretrain/bct_general/metrics.json:
      x: step
      y: [action_l1, held_out_action_l1_aloha, held_out_action_l1_metaworld, held_out_action_l1_calvin]
  - runs/policies/vkt_specialized-calvin/metrics.json:
      x: step
      y: [head_l1, held_out_action_l1]
