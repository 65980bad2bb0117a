# The paper profile with the real CALVIN in Table 1's Calvin column: CALVIN D -> D under CALVIN's own evaluation
# (docs/calvin.md), where the stand-in tabletop (`calvin`) was. `vkt profile paper-calvin`, in a venv with
# calvin_env installed from its repository. Its data: the calvin_dataset import of task_D_D/training, its evaluation:
# CALVIN's 1000 sequences on task_D_D/validation's environment, with CALVIN's validation phrasings. The paths are
# relative to the repository root (data/ is not tracked by git): put or link the dataset's task_D_D folder and
# CALVIN's calvin_models/conf/annotations/new_playtable_validation.yaml there, or give your own paths.
overrides: paper
profile: paper-calvin
environments:
  calvin: null  # the stand-in gives its place to the benchmark
  calvin_d:
    env: calvin_d
    options:
      dataset: data/calvin/task_D_D/validation  # the environment CALVIN evaluates in (its merged_config.yaml)
      annotations: data/calvin/new_playtable_validation.yaml
      cameras: [static]
      egl: true  # calvin_env's EGL renderer on a GPU node (false: PyBullet's CPU renderer)
    record_options: {training: data/calvin/task_D_D/training}
    demos_per_task: 1000000  # prepare imports this many annotated windows of task_D_D/training: all of them
    eval_repeats: 3
    eval_episodes: 1000  # CALVIN's 1000 evaluation sequences (start seeds do not change them)
samples:
  targets: {calvin: null, calvin_d: subtask}  # the release's Calvin targets: the chains over the whole subtask
pretrain:
  mix_weights: {calvin: null, calvin_d: 1.0}
  runs:
    vkt_general: {envs: [aloha, metaworld, calvin_d]}
    bct_general: {envs: [aloha, metaworld, calvin_d]}
    vkt_specialized_calvin: {envs: [calvin_d]}
    bct_specialized_calvin: {envs: [calvin_d]}
    vkt_general_end_effector: {envs: [aloha, metaworld, calvin_d]}
    vkt_general_chamfer: {envs: [aloha, metaworld, calvin_d]}
policies:  # the Calvin policies keep their names and run on the benchmark
  vkt_general-calvin: {env: calvin_d}
  bct_general-calvin: {env: calvin_d}
  vkt_specialized-calvin: {env: calvin_d}
  bct_specialized-calvin: {env: calvin_d}
  vkt_end_effector-calvin: {env: calvin_d}
  vkt_specialized-calvin-data1: {env: calvin_d}
  vkt_specialized-calvin-data5: {env: calvin_d}
  vkt_specialized-calvin-data20: {env: calvin_d}
  vkt_specialized-calvin-data50: {env: calvin_d}
  vkt_specialized-calvin-step5000: {env: calvin_d}
  vkt_specialized-calvin-step10000: {env: calvin_d}
  vkt_specialized-calvin-step25000: {env: calvin_d}
openx:
  datasets:
    calvin: {source: calvin_d}  # CALVIN's own static-camera frames, annotated as the stand-in's were
