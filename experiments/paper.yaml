# The paper profile (Implementation Details and protocols): CLIP ViT-B/16 at 224 px with LoRA, L=8, T=20, N=100,
# D=512, batch 96, 50k steps, the paper's demonstration and evaluation counts. For a GPU cluster:
#   vkt weights && vkt profile paper && vkt sweep ... (docs/gpu-cluster.md); CLIP's weights load from weights/,
#   which `vkt weights` fills once where the model hub is reachable.
# What follows is merged onto experiments/default.yaml: a mapping merges key by key, null deletes the key (a run,
# a policy, or a field whose default then applies), any other value (a list too) replaces.
overrides: default
profile: paper
device: cuda  # never the CPU by accident: a stage on a machine without a usable GPU stops at once
environments:
  aloha:
    options: {width: 224, height: 224}
    demos_per_task: 50
    eval_repeats: 3
    eval_episodes: 100    # 3 runs x 100 episodes
    eval_max_steps: null  # the environment's own limit (ACT's 400)
  metaworld:
    options: {width: 224, height: 224}
    tasks: [bin-picking, stick-pull, faucet-open, push, drawer-open, shelf-place, peg-insert-side, sweep-into, pick-out-of-hole,
      assembly, disassemble, door-close, box-close, basketball, button-press, pick-place, dial-turn]
    demos_per_task: 100
    eval_repeats: 5       # the paper: 5 runs x 25 episodes per task
    eval_episodes: 25
    eval_max_steps: null  # the environment's own limit
  calvin:
    options: {width: 200, height: 200}
    demos_per_task: 1000
    eval_repeats: 3
    eval_episodes: 1000   # 3 runs x 1000 evaluation sequences
  kuka:
    options: {width: 224, height: 224}
    tasks: null           # the environment's own list: all 18 pairs
    demos_per_task: 5
    eval_episodes: 65
samples:
  horizon: 20
  stride: 1
  image_size: 224
  n_points: 100
  # the release's forecast targets: RLBench's chains from the current step to the next keyframe, Calvin's over the
  # whole subtask; ALOHA and the Kuka (not in the release) keep the fixed stride
  targets: {metaworld: keyframes, calvin: subtask}
model:  # the paper preset as it is: the default's overrides of its preset are dropped
  preset: paper
  dim: null
  depth: null
  mlp_dim: null
  cross_attention_dim: null
  point_head_hidden: null
  vision: null
  text: null
  loss: null
pretrain:
  train:
    steps: 50000
    batch_size: 96
    lr: 0.0003
    weight_decay: 0.001
    warmup_steps: 1000
    min_lr: 3.0e-06
    checkpoint_every: 1000
    keep_steps: [5000, 10000, 25000]
    log_every: 50
    workers: 8
  # 2D augmentation per environment (vkt_data.AugmentConfig fields), the paper's for the real robot (Sec. 4.3):
  # scaling, translation, rotation and perspective (no colour jitter), essential against overfitting 90 demos
  augment:
    kuka: {brightness: 0.0, contrast: 0.0, saturation: 0.0, hue: 0.0}
  # mix_weights: the default's, every environment of a general run equally, so no benchmark is favoured. The
  # paper gives no mixing odds; the release draws RLBench 0.7 and Calvin 0.3 (it has no ALOHA).
  runs:
    vkt_specialized_metaworld_targets: {targets: stride}  # vs keyframes (samples.targets)
    # one training seed per Table 1 cell, as the paper reports: the default's second seed (its replicates) is
    # dropped, about a third of the pretraining GPU time; `vkt profile paper-replicates` puts it back
    vkt_general: {seeds: [0]}
    bct_general: {seeds: [0]}
    vkt_specialized_aloha: {seeds: [0]}
    bct_specialized_aloha: {seeds: [0]}
    vkt_specialized_metaworld: {seeds: [0]}
    bct_specialized_metaworld: {seeds: [0]}
    vkt_specialized_calvin: {seeds: [0]}
    bct_specialized_calvin: {seeds: [0]}
heads:
  train: {steps: 20000, batch_size: 96, lr: 0.0003, warmup_steps: 500, checkpoint_every: 1000, log_every: 50, workers: 8}
policies:
  # the ablations get their environment's full evaluation, as Table 1's cells (the default runs them smaller)
  vkt_end_effector-aloha: {eval_repeats: null}
  vkt_end_effector-metaworld: {eval_repeats: null}
  vkt_end_effector-calvin: {eval_repeats: null}
  vkt_single_view-metaworld: {eval_repeats: null}
  vkt_chamfer-metaworld: {eval_repeats: null}
  vkt_targets-metaworld: {eval_repeats: null}
  vkt_specialized-calvin-data25: null  # the default's points of Fig. A3 and A2, replaced by the paper's
  vkt_specialized-calvin-step100: null
  vkt_specialized-calvin-data1: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.01, seeds: [0]}
  vkt_specialized-calvin-data5: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.05, seeds: [0]}
  vkt_specialized-calvin-data20: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.2, seeds: [0]}
  vkt_specialized-calvin-data50: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.5, seeds: [0]}
  vkt_specialized-calvin-step5000: {backbone: vkt_specialized_calvin, env: calvin, backbone_step: 5000, seeds: [0]}
  vkt_specialized-calvin-step10000: {backbone: vkt_specialized_calvin, env: calvin, backbone_step: 10000, seeds: [0]}
  vkt_specialized-calvin-step25000: {backbone: vkt_specialized_calvin, env: calvin, backbone_step: 25000, seeds: [0]}
execution: {execute: 10}  # docs/paper-choices.md: the paper states no execution horizon

image_free:  # not in the paper: the no-vision reference every report shows
  model: {hidden: 256, layers: 3}
  seeds: null      # one fit, the profile's seed, as the one training seed of each cell
  train: {steps: 5000, checkpoint_every: 1000}

openx:  # the paper: four datasets, 80 annotated videos; the whole network fine-tuned (VKT) or trained from scratch (BCT)
  videos: 20
  validation_videos: 4
  pretrain: {steps: 20000, batch_size: 96, lr: 0.0003, warmup_steps: 1000, checkpoint_every: 1000, log_every: 50, workers: 8}
  finetune: {steps: 5000, batch_size: 96, lr: 0.0001, warmup_steps: 500, checkpoint_every: 1000, log_every: 50, workers: 8}
