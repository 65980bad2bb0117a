# The smoke profile: every stage, table and figure of the default profile at toy scale, in minutes on 2 CPU
# cores; CI runs it. Install with `vkt profile smoke` (or run it in a copy, as tests/e2e does).
# What follows is merged onto experiments/default.yaml: a mapping merges key by key, null deletes the key (a run,
# a policy, or a field whose default then applies), any other value (a list too) replaces.
overrides: default
profile: smoke
environments:  # one or two tasks, two demonstrations, one short evaluation episode, inline (no worker
  # processes), one held-out demonstration per task
  aloha:
    demos_per_task: 2
    eval_repeats: 1
    eval_episodes: 1
    eval_max_steps: 12
    eval_workers: 1
    validation_demos_per_task: 1
    validation_steps: 4
  metaworld:
    tasks: [button-press, drawer-open]
    demos_per_task: 2
    eval_repeats: 1
    eval_episodes: 1
    eval_max_steps: 12
    eval_workers: 1
    validation_demos_per_task: 1
    validation_steps: 4
  calvin:
    demos_per_task: 2
    eval_repeats: 1
    eval_episodes: 1
    eval_max_steps: 12
    eval_workers: 1
    validation_demos_per_task: 1
    validation_steps: 4
  kuka:
    tasks: [cup_into_blue_box]
    demos_per_task: 2
    eval_episodes: 2
    eval_max_steps: 12
    eval_workers: 1
    validation_steps: 2
samples: {horizon: 4, image_size: 32, n_points: 16, targets: null}  # targets: the fixed stride everywhere
model:  # the smoke preset as it is: the default's overrides of its preset are dropped
  preset: smoke
  dim: null
  depth: null
  mlp_dim: null
  cross_attention_dim: null
  point_head_hidden: null
  vision: null
  text: null
pretrain:
  train: {steps: 12, batch_size: 8, lr: 0.001, warmup_steps: 2, checkpoint_every: 6, keep_steps: [6], log_every: 3, workers: 0}
  runs:
    vkt_specialized_metaworld_targets: null  # the forecast-target ablation is not smoked
    # Table 1's second training seed is not smoked: one seed per cell (the pooling has its own tests)
    vkt_general: {seeds: [0]}
    bct_general: {seeds: [0]}
    vkt_specialized_aloha: {seeds: [0]}
    bct_specialized_aloha: {seeds: [0]}
    vkt_specialized_metaworld: {seeds: [0]}
    bct_specialized_metaworld: {seeds: [0]}
    vkt_specialized_calvin: {seeds: [0]}
    bct_specialized_calvin: {seeds: [0]}
heads:
  train: {steps: 8, batch_size: 8, warmup_steps: 2, checkpoint_every: 8, log_every: 2}
policies:
  vkt_targets-metaworld: null  # its backbone is not smoked
  vkt_end_effector-aloha: null  # the end-effector ablation on one environment (Table A1's other cells read --)
  vkt_end_effector-calvin: null
  vkt_specialized-calvin-data25: null
  vkt_specialized-calvin-step100: null
  vkt_specialized-calvin-data50: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.5}
  vkt_specialized-calvin-step6: {backbone: vkt_specialized_calvin, env: calvin, backbone_step: 6}
image_free:
  seeds: [0]
  model: {hidden: 16, layers: 1}
  train: {steps: 20, batch_size: 32}
openx:
  datasets: {calvin: null, kuka: null}  # two of the four stand-ins: every Open-X stage, row and bar still made
  videos: 2
  validation_videos: 1
  pretrain: {steps: 6, batch_size: 4, lr: 0.001, warmup_steps: 1, checkpoint_every: 3, log_every: 3}
  finetune: {steps: 4, batch_size: 4, lr: 0.001, warmup_steps: 1, checkpoint_every: 2, log_every: 2}
