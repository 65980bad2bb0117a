# The paper profile (Implementation Details and protocols): CLIP ViT-B/16 at 224 px with LoRA, L=8, T=20, N=100,
# D=512, batch 96, 50k steps, the paper's demonstration and evaluation counts. For a GPU cluster:
#   vkt profile paper && dvc repro       (or `vkt sweep` on Slurm). CLIP weights load from the hub id or a path.
profile: paper
seed: 0
environments:
  aloha:
    env: aloha
    options:
      cameras: [top]
      width: 224
      height: 224
    demos_per_task: 50
    eval_runs: 3
    eval_episodes: 100
  metaworld:
    env: metaworld
    options:
      cameras: [front, left, right]
      width: 224
      height: 224
    tasks: [bin-picking, stick-pull, faucet-open, push, drawer-open, shelf-place, peg-insert-side, sweep-into, pick-out-of-hole,
      assembly, disassemble, door-close, box-close, basketball, button-press, pick-place, dial-turn]
    demos_per_task: 100
    eval_runs: 5
    eval_episodes: 25
  calvin:
    env: calvin
    options: {width: 200, height: 200}
    demos_per_task: 1000
    eval_runs: 3
    eval_episodes: 1000
  kuka:
    env: kuka
    options: {width: 224, height: 224}
    record_options: {record_frames: true}
    demos_per_task: 5
    eval_runs: 1
    eval_episodes: 65
samples:
  horizon: 20
  stride: 1
  image_size: 224
  n_points: 100
  # the release's forecast targets: RLBench's chains from the current step to the next keyframe, Calvin's over the
  # whole subtask; ALOHA and the Kuka (not in the release) keep the fixed stride
  targets: {metaworld: keyframes, calvin: subtask}
model: {preset: paper}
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
  # The paper gives no mixing odds; the release draws RLBench 0.7 and Calvin 0.3 (it has no ALOHA). Ours: every
  # environment of a general run equally, so no benchmark is favoured.
  mix_weights: {aloha: 1.0, metaworld: 1.0, calvin: 1.0}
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
    vkt_specialized_metaworld_targets: {variant: vkt, envs: [metaworld], targets: stride}  # vs keyframes
heads:
  train: {steps: 20000, batch_size: 96, lr: 0.0003, warmup_steps: 500, checkpoint_every: 1000, log_every: 50, workers: 8}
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
  vkt_chamfer-metaworld: {backbone: vkt_general_chamfer, env: metaworld}
  vkt_targets-metaworld: {backbone: vkt_specialized_metaworld_targets, env: metaworld}
  vkt_specialized-calvin-data1: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.01}
  vkt_specialized-calvin-data5: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.05}
  vkt_specialized-calvin-data20: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.2}
  vkt_specialized-calvin-data50: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.5}
  vkt_specialized-calvin-step5000: {backbone: vkt_specialized_calvin, env: calvin, backbone_step: 5000}
  vkt_specialized-calvin-step10000: {backbone: vkt_specialized_calvin, env: calvin, backbone_step: 10000}
  vkt_specialized-calvin-step25000: {backbone: vkt_specialized_calvin, env: calvin, backbone_step: 25000}
execution: {execute: 10}

image_free:  # not in the paper: the no-vision reference every report shows
  train: {hidden: 256, layers: 3, steps: 5000, batch_size: 256, lr: 0.001}

openx:  # the paper: four datasets, 80 annotated videos; the whole network fine-tuned (VKT) or trained from scratch (BCT)
  datasets:
    aloha: {source: aloha, camera: top}
    metaworld: {source: metaworld, camera: front}
    calvin: {source: calvin, camera: static}
    kuka: {source: kuka, camera: front}
  videos: 20
  validation_videos: 4
  frame_stride: 1
  annotation_noise: 1.0
  pretrain: {steps: 20000, batch_size: 96, lr: 0.0003, warmup_steps: 1000, checkpoint_every: 1000, log_every: 50, workers: 8}
  finetune: {steps: 5000, batch_size: 96, lr: 0.0001, warmup_steps: 500, checkpoint_every: 1000, log_every: 50, workers: 8}
