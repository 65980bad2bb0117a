# The default profile: what `make repro` runs on one 2-core CPU machine, end to end, with real numbers at reduced
# scale (tiny CLIP towers trained from scratch, few demonstrations, few evaluation episodes). Its home is
# experiments/default.yaml and params.yaml its installed copy: edit the former, then run `vkt profile default`.
# experiments/smoke.yaml (CI) and experiments/paper.yaml (the paper's sizes) hold only what they change of it
# (`overrides: default`), so a run or a policy added here is in every profile unless one deletes it (`name: null`):
#   vkt profile paper        (installs it, resolved, as params.yaml; `vkt profile default` restores this one)
profile: default
seed: 0
# where every network trains and runs (pretrain, fit-head, fit-image-free, the Open-X stages, evaluate, vkt eval,
# vkt control): cuda (this process's GPU, cuda:LOCAL_RANK under torchrun; a stage that finds none stops at once,
# naming what torch found), cpu, or auto (a GPU where there is one, else the CPU). A checkpoint resumes on the
# kind of device it was trained on only (vkt_train.config)
device: auto

environments:  # each: how `prepare` records it and how `evaluate` runs it (vkt_envs registry names)
  # validation_demos_per_task: held-out demonstrations (data/validation/<env>, seeds of their own; nothing trains on
  # them), validation_steps: the evenly spaced steps of each where the held-out errors are measured (docs/results.md)
  aloha:
    env: aloha
    options: {cameras: [top], width: 64, height: 48}
    demos_per_task: 8
    eval_repeats: 2       # the paper: 3 independent runs x 100 episodes
    eval_episodes: 10     # 2 repeats x 10 episodes a training seed: 40 for each Table 1 cell over its two seeds
    eval_max_steps: 350   # the expert's successes: 276-296 steps on 32 evaluation seeds; the environment's limit is 400
    validation_demos_per_task: 2
    validation_steps: 8
  metaworld:  # RLBench's stand-in; the paper profile runs all 17 tasks
    env: metaworld
    options: {cameras: [front, left, right], width: 64, height: 64}
    # five tasks that need vision: their objects and goals move with the seed, so the image-free reference solves
    # at most 15% of them (0-15% with these 4 demonstrations a task, 0-5% with 30) while the expert solves 95-100%
    # (benchmarks/vision_dependence.py; README "Tasks that need vision")
    tasks: [push, pick-place, shelf-place, basketball, pick-out-of-hole]
    demos_per_task: 4
    eval_repeats: 2       # the paper: 5 runs x 25 episodes per task
    eval_episodes: 2      # 2 repeats x 2 episodes x 5 tasks a training seed: 40 for each Table 1 cell
    eval_max_steps: 150   # the experts' longest successes: 59-126 steps; the environment's own limit is 300
    validation_demos_per_task: 2
    validation_steps: 8
  calvin:  # Calvin D's stand-in: play data, 5-task evaluation sequences
    env: calvin
    options: {width: 64, height: 64}
    demos_per_task: 12    # play episodes of 5 subtasks
    eval_repeats: 2       # the paper: 3 runs x 1000 evaluation sequences
    eval_episodes: 10     # as ALOHA's: 40 sequences for each Table 1 cell
    validation_demos_per_task: 3  # play episodes
    validation_steps: 8
  kuka:  # the real Kuka's stand-in
    env: kuka
    options: {width: 64, height: 64}
    record_options: {record_frames: true}
    tasks: [cup_into_blue_box, ball_into_red_box, orange_into_blue_box]
    demos_per_task: 3     # the paper: 5 per pair, 18 pairs
    eval_repeats: 1
    eval_episodes: 6      # the paper: 65 trials
    validation_demos_per_task: 1
    validation_steps: 4   # a pick-and-place demonstration is a few frames of one macro action

# Real datasets (none ship): name -> {format, source, and the options of its importer}, imported into
# data/imported/<name> by the import stage; a pretrain run lists the name in its envs. docs/your-data.md
imports: {}

samples:  # vkt_data.SampleConfig
  horizon: 8              # T
  stride: 2
  image_size: 48
  n_points: 32            # N
  targets: stride         # the forecast chains: "stride", "keyframes", "subtask", or per env ({metaworld: keyframes})

model:  # a vkt_model preset and its overrides (the run sets variant, horizon, n_points, image size, action sizes)
  preset: default
  dim: 64
  depth: 2
  mlp_dim: 128
  cross_attention_dim: 32
  point_head_hidden: 128
  vision: {patch_size: 8, width: 64, layers: 2, heads: 2, mlp_dim: 128}  # input size: samples.image_size
  text: {width: 64, layers: 1, heads: 2, mlp_dim: 128}
  loss: {backend: exact}

pretrain:
  # workers: one loader process prepares the batches on the second core (vkt_general's 300 steps: 107 s without
  # it, 62 s with it, here); one intra-op thread each (Makefile). lr: 0.002 fits faster than 0.0005 did (the push
  # control at 1500 steps: training L1 VKT 0.116 vs 0.141, BCT 0.077 vs 0.092; README "Positive controls")
  train: {steps: 300, batch_size: 16, lr: 0.002, warmup_steps: 30, checkpoint_every: 100, keep_steps: [100], log_every: 20, workers: 1}
  augment: {}      # environment -> vkt_data.AugmentConfig fields: 2D augmentation of its samples (none here)
  mix_weights: {aloha: 1.0, metaworld: 1.0, calvin: 1.0}  # odds of each environment in a general run
  # seeds: Table 1's cells train once per seed, the first under the run's name, each other as a replicate
  # <run>-seed<s> with its policies <policy>-seed<s> (vkt_pipeline.replicates); the tables pool the replicates,
  # so each cell's interval holds training variance. The ablations train one seed.
  runs:
    vkt_general: {variant: vkt, envs: [aloha, metaworld, calvin], seeds: [0, 1]}
    bct_general: {variant: bct, envs: [aloha, metaworld, calvin], seeds: [0, 1]}
    vkt_specialized_aloha: {variant: vkt, envs: [aloha], seeds: [0, 1]}
    bct_specialized_aloha: {variant: bct, envs: [aloha], seeds: [0, 1]}
    vkt_specialized_metaworld: {variant: vkt, envs: [metaworld], seeds: [0, 1]}
    bct_specialized_metaworld: {variant: bct, envs: [metaworld], seeds: [0, 1]}
    vkt_specialized_calvin: {variant: vkt, envs: [calvin], seeds: [0, 1]}
    bct_specialized_calvin: {variant: bct, envs: [calvin], seeds: [0, 1]}
    vkt_specialized_kuka: {variant: vkt, envs: [kuka]}
    bct_specialized_kuka: {variant: bct, envs: [kuka]}
    vkt_general_end_effector: {variant: vkt, envs: [aloha, metaworld, calvin], chain: end_effector}
    vkt_single_view_metaworld: {variant: single_view, envs: [metaworld]}
    vkt_general_chamfer: {variant: vkt, envs: [aloha, metaworld, calvin], loss: chamfer}  # EMD vs Chamfer
    vkt_specialized_metaworld_targets: {variant: vkt, envs: [metaworld], targets: keyframes}  # vs samples.targets

heads:
  train: {steps: 200, batch_size: 16, lr: 0.001, warmup_steps: 20, checkpoint_every: 100, log_every: 20}

policies:  # backbone-environment; VKT policies fit a head, BCT policies use their own. A name's -stepN must be
  # its backbone_step (one of keep_steps) and -dataN its data_fraction in percent: params check both. A policy
  # is fitted on each of its run's seeds unless its own `seeds` narrows them. The ablations (one training seed)
  # evaluate one repeat of their environment's (10 episodes, Meta-World 2 x 5 tasks)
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
  vkt_end_effector-aloha: {backbone: vkt_general_end_effector, env: aloha, eval_repeats: 1}
  vkt_end_effector-metaworld: {backbone: vkt_general_end_effector, env: metaworld, eval_repeats: 1}
  vkt_end_effector-calvin: {backbone: vkt_general_end_effector, env: calvin, eval_repeats: 1}
  vkt_single_view-metaworld: {backbone: vkt_single_view_metaworld, env: metaworld, eval_repeats: 1}
  vkt_chamfer-metaworld: {backbone: vkt_general_chamfer, env: metaworld, eval_repeats: 1}
  vkt_targets-metaworld: {backbone: vkt_specialized_metaworld_targets, env: metaworld, eval_repeats: 1}
  vkt_specialized-calvin-data25: {backbone: vkt_specialized_calvin, env: calvin, data_fraction: 0.25, eval_repeats: 1, seeds: [0]}
  vkt_specialized-calvin-step100: {backbone: vkt_specialized_calvin, env: calvin, backbone_step: 100, eval_repeats: 1, seeds: [0]}

execution: {execute: 4}  # vkt_heads.ExecutionConfig: actions executed per prediction (or ensemble: true)

image_free:  # per environment, the image-free baseline (joints + instruction -> actions) shown beside every result
  model: {hidden: 128, layers: 2}  # vkt_baselines.ImageFreeConfig (samples.horizon sets its horizon)
  seeds: [0, 1]    # one fit per training seed (default: [seed]), as Table 1's runs; the tables pool the replicates
  train: {steps: 1500, batch_size: 256, lr: 0.001, weight_decay: 0.0001, warmup_steps: 0, grad_clip: null, checkpoint_every: 500, log_every: 100}

openx:  # the Open-X stand-in (paper Sec. 4.4): keypoint-annotated videos of four robots, no robot model in training
  datasets:  # name: the recorded environment annotated, in one view (Open-X keeps one canonical view)
    aloha: {source: aloha, camera: top}
    metaworld: {source: metaworld, camera: front}
    calvin: {source: calvin, camera: static}
    kuka: {source: kuka, camera: front}
  videos: 8               # per dataset (the paper: 80 videos over four datasets)
  validation_videos: 2    # the last ones: held out for the action L1
  frame_stride: 1         # annotate every k-th frame
  annotation_noise: 1.0   # pixels: the annotators' clicking error (std)
  pretrain: {steps: 200, batch_size: 16, lr: 0.0005, warmup_steps: 20, checkpoint_every: 100, log_every: 20}
  finetune: {steps: 100, batch_size: 16, lr: 0.0005, warmup_steps: 10, checkpoint_every: 50, log_every: 10}
