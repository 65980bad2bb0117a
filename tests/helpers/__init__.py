"""What several test modules share, so none imports another (pytest puts tests/ on the path: pyproject.toml).

- `toy_env`: a planar two-link arm with a reach and a fold task, its expert and test doubles (a policy that stands
  still), registered as environment "toy" where a pipeline test needs one.
- `workspace`: a copy of the repository on the smoke profile to run stages and `dvc repro` in.
- `lerobot_v3`, `calvin_files`, `rlbench_files`, `aloha_act_files`, `keypoint_files`: small datasets written as
  each format documents, for the importers.
- `regression`: the trainer's toy regression; `views`: two cameras and a pinhole projection.
"""
