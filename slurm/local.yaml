# Runs the sweep on this machine, without Slurm, through submitit's local executor:
#   vkt sweep --cluster slurm/local.yaml
# Stages run one after another; within a stage, at most array_parallelism tasks at once. A task that passes
# timeout_min is stopped and started again (at most max_retries times), resuming where it stopped.
cluster: local
gpus_per_node: 0        # CUDA_VISIBLE_DEVICES of each task ({default: 0, pretrain: 1} on a machine with a GPU)
cpus_per_task: 1        # evaluate's worker processes, where the environment sets no eval_workers
array_parallelism: 2    # tasks at once; with cpus_per_task, fit it to this machine's cores
timeout_min: 1440
max_retries: 3
log_folder: slurm/logs/%j
