# The smoke profile: every stage, table and figure of the default profile at toy scale, in minutes on 2 CPU
# cores; CI runs it. Install with `vkt profile smoke` (or run it in a copy, as tests/e2e does).
profile: smoke
seed: 0
environments:
  aloha:
    env: aloha
    options:
      cameras: [top]
      width: 64
      height: 48
    demos_per_task: 2
    eval_runs: 1
    eval_episodes: 1
    eval_max_steps: 12
    eval_workers: 1
  metaworld:
    env: metaworld
    options:
      cameras: [front, left, right]
      width: 64
      height: 64
    tasks: [button-press, drawer-open]
    demos_per_task: 2
    eval_runs: 1
    eval_episodes: 1
    eval_max_steps: 12
    eval_workers: 1
  calvin:
    env: calvin
    options: {width: 64, height: 64}
    demos_per_task: 2
    eval_runs: 1
    eval_episodes: 1
    eval_max_steps: 12
    eval_workers: 1
  kuka:
    env: kuka
    options: {width: 64, height: 64}
    record_options: {record_frames: true}
    tasks: [cup_into_blue_box]
    demos_per_task: 2
    eval_runs: 1
    eval_episodes: 2
    eval_max_steps: 12
    eval_workers: 1
samples: {horizon: 4, stride: 2, image_size: 32, n_points: 16}
model:
  preset: smoke
  loss: {backend: exact}
pretrain:
  train:
    steps: 12
    batch_size: 8
    lr: 0.001
    warmup_steps: 2
    checkpoint_every: 6
    keep_steps: [6]
    log_every: 3
  augment: {}      # environment -> vkt_data.AugmentConfig fields: 2D augmentation of its samples (none here)
  mix_weights: {aloha: 1.0, metaworld: 1.0, calvin: 1.0}  # odds of each environment in a general run
  runs:
    vkt_general:
      variant: vkt
      envs: [aloha, metaworld, calvin]
    bct_general:
      variant: bct
      envs: [aloha, metaworld, calvin]
    vkt_specialized_aloha:
      variant: vkt
      envs: [aloha]
    bct_specialized_aloha:
      variant: bct
      envs: [aloha]
    vkt_specialized_metaworld:
      variant: vkt
      envs: [metaworld]
    bct_specialized_metaworld:
      variant: bct
      envs: [metaworld]
    vkt_specialized_calvin:
      variant: vkt
      envs: [calvin]
    bct_specialized_calvin:
      variant: bct
      envs: [calvin]
    vkt_specialized_kuka:
      variant: vkt
      envs: [kuka]
    bct_specialized_kuka:
      variant: bct
      envs: [kuka]
    vkt_general_end_effector:
      variant: vkt
      envs: [aloha, metaworld, calvin]
      chain: end_effector
    vkt_single_view_metaworld:
      variant: single_view
      envs: [metaworld]
    vkt_general_chamfer: {variant: vkt, envs: [aloha, metaworld, calvin], loss: chamfer}
heads:
  train: {steps: 8, batch_size: 8, lr: 0.001, warmup_steps: 2, checkpoint_every: 8, log_every: 2}
policies:
  vkt_general-aloha: {backbone: vkt_general, env: aloha}
  vkt_general-metaworld: {backbone: vkt_general, env: metaworld}
  vkt_general-calvin: {backbone: vkt_general, env: calvin}
  bct_general-aloha: {backbone: bct_general, env: aloha}
  bct_general-metaworld: {backbone: bct_general, env: metaworld}
  bct_general-calvin: {backbone: bct_general, env: calvin}
  vkt_specialized-aloha: {backbone: vkt_specialized_aloha, env: aloha}
  bct_specialized-aloha: {backbone: bct_specialized_aloha, env: aloha}
  vkt_specialized-metaworld: {backbone: vkt_specialized_metaworld, env: metaworld}
  bct_specialized-metaworld: {backbone: bct_specialized_metaworld, env: metaworld}
  vkt_specialized-calvin: {backbone: vkt_specialized_calvin, env: calvin}
  bct_specialized-calvin: {backbone: bct_specialized_calvin, env: calvin}
  vkt_specialized-kuka: {backbone: vkt_specialized_kuka, env: kuka}
  bct_specialized-kuka: {backbone: bct_specialized_kuka, env: kuka}
  vkt_end_effector-aloha: {backbone: vkt_general_end_effector, env: aloha}
  vkt_end_effector-metaworld: {backbone: vkt_general_end_effector, env: metaworld}
  vkt_end_effector-calvin: {backbone: vkt_general_end_effector, env: calvin}
  vkt_single_view-metaworld: {backbone: vkt_single_view_metaworld, env: metaworld}
  vkt_specialized-calvin-data50: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.5}
  vkt_specialized-calvin-step6: {backbone: vkt_specialized_calvin, env: calvin, backbone_step: 6}
  vkt_chamfer-metaworld: {backbone: vkt_general_chamfer, env: metaworld}
execution: {execute: 4}

image_free:
  train: {hidden: 16, layers: 1, steps: 20, batch_size: 32, lr: 0.001}

openx:
  datasets:
    aloha: {source: aloha, camera: top}
    metaworld: {source: metaworld, camera: front}
    calvin: {source: calvin, camera: static}
    kuka: {source: kuka, camera: front}
  videos: 2
  validation_videos: 1
  frame_stride: 1
  annotation_noise: 1.0
  pretrain: {steps: 6, batch_size: 4, lr: 0.001, warmup_steps: 1, checkpoint_every: 3, log_every: 3}
  finetune: {steps: 4, batch_size: 4, lr: 0.001, warmup_steps: 1, checkpoint_every: 2, log_every: 2}
