"""vkt_core: what every package of the workspace shares, below all of them and depending on none.

- `vkt_core.atomic_files`: files written whole or not at all (a temporary file beside the target, renamed).
- `vkt_core.records`: the one writer and reader of JSON record files (finite numbers only, named when not).
- `vkt_core.names`: the "did you mean" hint of a message that refuses an unknown name.
- `vkt_core.evaluation`: the one record every evaluation protocol returns.
- `vkt_core.interfaces`: Env, Policy, Observation, ActionSpace, StepResult, what every environment and policy
  follows, and the checks of the tasks and cameras an environment is made with.
- `vkt_core.configs`: how a mapping of settings becomes a config dataclass (params.yaml's sections, an
  environment's options, controls.yaml): known names with a did-you-mean, annotated types, named errors.
"""
