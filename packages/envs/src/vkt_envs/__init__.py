"""vkt_envs: simulated environments, scripted experts, the recorder and evaluators, behind the interfaces of
`vkt_core.interfaces` (Env, Policy, Observation, ActionSpace, StepResult; an environment's evaluation protocol is
its registry entry's `protocol`).

registry    the environments by name, each with its typed entry (`Environment`), and `EnvFactory`
recording   record_tasks(env, rollout, tasks, demos_per_task, seed): the one recorder, demonstrations as vkt_data
            Episodes with chain labels, each from seeds of its own (vkt_envs.seeds.episode_seed)
evaluation  evaluate_tasks(make_env, make_policy, tasks, episodes, start_seed): seeded episodes in worker processes
"""
