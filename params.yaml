# params.yaml as `vkt profile default` installs it: experiments/default.yaml.
# Every setting is spelt out, a default of code written as its value. DVC reads this file; the profiles
# live in experiments/: edit them there, then install again (an edit here, such as `dvc exp run
# --set-param` makes, lasts until the next install). `vkt profile default` (or `git checkout params.yaml`)
# restores the default.

profile: default
seed: 0
device: auto
environments:
  aloha:
    env: aloha
    options:
      cameras: [top]
      width: 64
      height: 48
    record_options: {}
    recording: environment
    tasks: []
    demos_per_task: 8
    eval_repeats: 2
    eval_episodes: 10
    eval_start_seed: 1073741824
    eval_max_steps: 350
    eval_workers: null
    validation_demos_per_task: 2
    validation_steps: 8
  metaworld:
    env: metaworld
    options:
      cameras: [front, left, right]
      width: 64
      height: 64
    record_options: {}
    recording: environment
    tasks: [push, pick-place, shelf-place, basketball, pick-out-of-hole]
    demos_per_task: 4
    eval_repeats: 2
    eval_episodes: 2
    eval_start_seed: 1073741824
    eval_max_steps: 150
    eval_workers: null
    validation_demos_per_task: 2
    validation_steps: 8
  calvin:
    env: calvin
    options: {width: 64, height: 64}
    record_options: {}
    recording: environment
    tasks: []
    demos_per_task: 12
    eval_repeats: 2
    eval_episodes: 10
    eval_start_seed: 1073741824
    eval_max_steps: null
    eval_workers: null
    validation_demos_per_task: 3
    validation_steps: 8
  kuka:
    env: kuka
    options: {width: 64, height: 64}
    record_options: {record_frames: true}
    recording: environment
    tasks: [cup_into_blue_box, ball_into_red_box, orange_into_blue_box]
    demos_per_task: 3
    eval_repeats: 1
    eval_episodes: 6
    eval_start_seed: 1073741824
    eval_max_steps: null
    eval_workers: null
    validation_demos_per_task: 1
    validation_steps: 4
imports: {}
samples:
  horizon: 8
  stride: 2
  image_size: 48
  start: any
  gripper_dim: -1
  rest_tolerance: 0.001
  min_views: null
  n_points: 32
  targets: {aloha: stride, metaworld: stride, calvin: stride, kuka: stride}
model:
  preset: default
  dim: 64
  depth: 2
  heads: 4
  mlp_dim: 128
  cross_attention_dim: 32
  point_head_hidden: 128
  action_head_hidden: 62
  action_head_kernel: 3
  vision:
    pretrained: null
    patch_size: 8
    width: 64
    layers: 2
    heads: 2
    mlp_dim: 128
    finetune: full
    lora_rank: 8
    lora_alpha: 8
    lora_dropout: 0.0
    lora_targets: [q_proj, v_proj, out_proj]
  text: {pretrained: null, vocab_size: 49408, max_length: 77, width: 64, layers: 1, heads: 2, mlp_dim: 128, finetune: frozen,
    cache_size: 4096}
  loss: {backend: exact, p: 1, sinkhorn_blur: 0.05, sinkhorn_scaling: 0.5, sinkhorn_debias: true, threads: 0, consistency_weight: 0.0}
pretrain:
  train:
    steps: 300
    batch_size: 16
    lr: 0.002
    weight_decay: 0.001
    warmup_steps: 30
    min_lr: 3.0e-06
    grad_clip: 1.0
    accumulate: 1
    checkpoint_every: 100
    keep_steps: [100]
    workers: 1
    bf16: true
    log_every: 20
    wandb: disabled
  augment: {}
  mix_weights: {aloha: 1.0, metaworld: 1.0, calvin: 1.0, kuka: 1.0}
  runs:
    vkt_general:
      variant: vkt
      envs: [aloha, metaworld, calvin]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: null
    bct_general:
      variant: bct
      envs: [aloha, metaworld, calvin]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: null
    vkt_specialized_aloha:
      variant: vkt
      envs: [aloha]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: null
    bct_specialized_aloha:
      variant: bct
      envs: [aloha]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: null
    vkt_specialized_metaworld:
      variant: vkt
      envs: [metaworld]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: null
    bct_specialized_metaworld:
      variant: bct
      envs: [metaworld]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: null
    vkt_specialized_calvin:
      variant: vkt
      envs: [calvin]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: null
    bct_specialized_calvin:
      variant: bct
      envs: [calvin]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: null
    vkt_specialized_kuka:
      variant: vkt
      envs: [kuka]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: null
    bct_specialized_kuka:
      variant: bct
      envs: [kuka]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: null
    vkt_general_end_effector:
      variant: vkt
      envs: [aloha, metaworld, calvin]
      chain: end_effector
      loss: null
      steps: null
      targets: null
      seed: null
    vkt_single_view_metaworld:
      variant: single_view
      envs: [metaworld]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: null
    vkt_general_chamfer:
      variant: vkt
      envs: [aloha, metaworld, calvin]
      chain: full
      loss: chamfer
      steps: null
      targets: null
      seed: null
    vkt_specialized_metaworld_targets:
      variant: vkt
      envs: [metaworld]
      chain: full
      loss: null
      steps: null
      targets: keyframes
      seed: null
    vkt_general-seed1:
      variant: vkt
      envs: [aloha, metaworld, calvin]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: 1
    bct_general-seed1:
      variant: bct
      envs: [aloha, metaworld, calvin]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: 1
    vkt_specialized_aloha-seed1:
      variant: vkt
      envs: [aloha]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: 1
    bct_specialized_aloha-seed1:
      variant: bct
      envs: [aloha]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: 1
    vkt_specialized_metaworld-seed1:
      variant: vkt
      envs: [metaworld]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: 1
    bct_specialized_metaworld-seed1:
      variant: bct
      envs: [metaworld]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: 1
    vkt_specialized_calvin-seed1:
      variant: vkt
      envs: [calvin]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: 1
    bct_specialized_calvin-seed1:
      variant: bct
      envs: [calvin]
      chain: full
      loss: null
      steps: null
      targets: null
      seed: 1
heads:
  train:
    steps: 200
    batch_size: 16
    lr: 0.001
    weight_decay: 0.001
    warmup_steps: 20
    min_lr: 3.0e-06
    grad_clip: 1.0
    accumulate: 1
    checkpoint_every: 100
    keep_steps: []
    workers: 0
    bf16: true
    log_every: 20
    wandb: disabled
policies:
  vkt_general-aloha: {backbone: vkt_general, env: aloha, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  vkt_general-metaworld: {backbone: vkt_general, env: metaworld, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  vkt_general-calvin: {backbone: vkt_general, env: calvin, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  bct_general-aloha: {backbone: bct_general, env: aloha, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  bct_general-metaworld: {backbone: bct_general, env: metaworld, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  bct_general-calvin: {backbone: bct_general, env: calvin, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  vkt_specialized-aloha: {backbone: vkt_specialized_aloha, env: aloha, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  bct_specialized-aloha: {backbone: bct_specialized_aloha, env: aloha, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  vkt_specialized-metaworld: {backbone: vkt_specialized_metaworld, env: metaworld, data_fraction: 1.0, backbone_step: null,
    eval_repeats: null}
  bct_specialized-metaworld: {backbone: bct_specialized_metaworld, env: metaworld, data_fraction: 1.0, backbone_step: null,
    eval_repeats: null}
  vkt_specialized-calvin: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  bct_specialized-calvin: {backbone: bct_specialized_calvin, env: calvin, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  vkt_specialized-kuka: {backbone: vkt_specialized_kuka, env: kuka, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  bct_specialized-kuka: {backbone: bct_specialized_kuka, env: kuka, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  vkt_end_effector-aloha: {backbone: vkt_general_end_effector, env: aloha, data_fraction: 1.0, backbone_step: null, eval_repeats: 1}
  vkt_end_effector-metaworld: {backbone: vkt_general_end_effector, env: metaworld, data_fraction: 1.0, backbone_step: null,
    eval_repeats: 1}
  vkt_end_effector-calvin: {backbone: vkt_general_end_effector, env: calvin, data_fraction: 1.0, backbone_step: null, eval_repeats: 1}
  vkt_single_view-metaworld: {backbone: vkt_single_view_metaworld, env: metaworld, data_fraction: 1.0, backbone_step: null,
    eval_repeats: 1}
  vkt_chamfer-metaworld: {backbone: vkt_general_chamfer, env: metaworld, data_fraction: 1.0, backbone_step: null, eval_repeats: 1}
  vkt_targets-metaworld: {backbone: vkt_specialized_metaworld_targets, env: metaworld, data_fraction: 1.0, backbone_step: null,
    eval_repeats: 1}
  vkt_specialized-calvin-data25: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.25, backbone_step: null,
    eval_repeats: 1}
  vkt_specialized-calvin-step100: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 1.0, backbone_step: 100,
    eval_repeats: 1}
  vkt_general-aloha-seed1: {backbone: vkt_general-seed1, env: aloha, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  vkt_general-metaworld-seed1: {backbone: vkt_general-seed1, env: metaworld, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  vkt_general-calvin-seed1: {backbone: vkt_general-seed1, env: calvin, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  bct_general-aloha-seed1: {backbone: bct_general-seed1, env: aloha, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  bct_general-metaworld-seed1: {backbone: bct_general-seed1, env: metaworld, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  bct_general-calvin-seed1: {backbone: bct_general-seed1, env: calvin, data_fraction: 1.0, backbone_step: null, eval_repeats: null}
  vkt_specialized-aloha-seed1: {backbone: vkt_specialized_aloha-seed1, env: aloha, data_fraction: 1.0, backbone_step: null,
    eval_repeats: null}
  bct_specialized-aloha-seed1: {backbone: bct_specialized_aloha-seed1, env: aloha, data_fraction: 1.0, backbone_step: null,
    eval_repeats: null}
  vkt_specialized-metaworld-seed1: {backbone: vkt_specialized_metaworld-seed1, env: metaworld, data_fraction: 1.0, backbone_step: null,
    eval_repeats: null}
  bct_specialized-metaworld-seed1: {backbone: bct_specialized_metaworld-seed1, env: metaworld, data_fraction: 1.0, backbone_step: null,
    eval_repeats: null}
  vkt_specialized-calvin-seed1: {backbone: vkt_specialized_calvin-seed1, env: calvin, data_fraction: 1.0, backbone_step: null,
    eval_repeats: null}
  bct_specialized-calvin-seed1: {backbone: bct_specialized_calvin-seed1, env: calvin, data_fraction: 1.0, backbone_step: null,
    eval_repeats: null}
execution: {execute: 4, ensemble: false, ensemble_decay: 0.01}
image_free:
  model: {hidden: 128, layers: 2}
  seeds: [0, 1]
  train:
    steps: 1500
    batch_size: 256
    lr: 0.001
    weight_decay: 0.0001
    warmup_steps: 0
    min_lr: 3.0e-06
    grad_clip: null
    accumulate: 1
    checkpoint_every: 500
    keep_steps: []
    workers: 0
    bf16: true
    log_every: 100
    wandb: disabled
openx:
  datasets:
    aloha: {source: aloha, camera: top}
    metaworld: {source: metaworld, camera: front}
    calvin: {source: calvin, camera: static}
    kuka: {source: kuka, camera: front}
  videos: 8
  validation_videos: 2
  frame_stride: 1
  annotation_noise: 1.0
  pretrain:
    steps: 200
    batch_size: 16
    lr: 0.0005
    weight_decay: 0.001
    warmup_steps: 20
    min_lr: 3.0e-06
    grad_clip: 1.0
    accumulate: 1
    checkpoint_every: 100
    keep_steps: []
    workers: 0
    bf16: true
    log_every: 20
    wandb: disabled
  finetune:
    steps: 100
    batch_size: 16
    lr: 0.0005
    weight_decay: 0.001
    warmup_steps: 10
    min_lr: 3.0e-06
    grad_clip: 1.0
    accumulate: 1
    checkpoint_every: 50
    keep_steps: []
    workers: 0
    bf16: true
    log_every: 10
    wandb: disabled
