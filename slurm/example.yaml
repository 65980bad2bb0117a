# A Slurm cluster profile for `vkt sweep --cluster slurm/example.yaml` (slurm/README.md). Copy it to
# slurm/<yours>.yaml and set your cluster's partition, account and setup lines. Every field is optional; the
# defaults are in packages/pipeline/src/vkt_pipeline/cluster.py (ClusterProfile). The sizes below are for the paper
# profile (experiments/paper.yaml on experiments/default.yaml) on nodes with 80 GB GPUs, from the arithmetic that
# `vkt plan --profile paper --cluster slurm/example.yaml` prints (docs/gpu-cluster.md: each stage's GPU-hours, its
# longest task against its time limit and retries); none is measured on a cluster yet. Every time limit is at most
# 24 h (1440 min): a task that reaches it is requeued and resumes (pretraining and head fits from their last
# checkpoint, every 1000 steps; an evaluation from its finished repeats and, within one, from the episodes
# repeat_<k>.partial.pkl holds, written at least every 10 s), so a limit costs minutes, not the task.
cluster: slurm
partition: gpu
account: null           # --account, where the cluster bills one
qos: null               # --qos
constraint: null        # --constraint, e.g. "a100|h100"
# The four resource fields take one value for every stage, or {default: ..., <stage>: ..., <stage>@<pattern>: ...}:
# stages prepare, import, pretrain, fit_head, evaluate, fit_image_free, evaluate_image_free, openx_prepare,
# openx_pretrain, openx_finetune, aggregate, report; `<stage>@<pattern>` sets the stage's tasks whose foreach key
# matches the shell pattern (fit_head@bct_*: the BCT policies), before the stage's own value.
gpus_per_node:  # pretrain and openx_pretrain with more than 1: one DDP process per GPU
  # pretraining on two GPUs, as the paper's 22 h on a dual A6000 server; every stage that runs a network gets
  # one, as the paper profile's `device: cuda` asks (a task without stops at once), the image-free baseline's
  # small MLP too; a BCT policy's fit_head writes its policy.json (its heads were trained with the backbone):
  # seconds, no network, no GPU
  {default: 0, pretrain: 2, fit_head: 1, "fit_head@bct_*": 0, evaluate: 1, fit_image_free: 1,
   evaluate_image_free: 1, openx_pretrain: 2, openx_finetune: 1}
cpus_per_task:  # evaluate and evaluate_image_free: their worker processes (where the environment sets no eval_workers)
  {default: 4, prepare: 8, pretrain: 16, fit_head: 8, "fit_head@bct_*": 1, evaluate: 16, evaluate_image_free: 16,
   openx_prepare: 8, openx_pretrain: 16, openx_finetune: 8}
mem_gb: {default: 16, prepare: 32, pretrain: 128, fit_head: 64, "fit_head@bct_*": 8, evaluate: 64, openx_pretrain: 128,
         openx_finetune: 64}
timeout_min:  # minutes, each at most 1440; `vkt plan` flags a task that needs more legs than max_retries allow
  # pretrain: the longest run (Meta-World's three views) about 40 h on 2 GPUs: 2 legs; fit_head (VKT): the frozen
  # backbone's forward, about 11 h for Meta-World: 1 leg; evaluate: a few hours on its GPU and 16 workers;
  # evaluate_image_free: the paper profile's Meta-World and Calvin took 3.7-3.9 h on 4 workers, about 1 h on 16;
  # fit_image_free: minutes on CPU; prepare: the paper's demonstrations record for hours, resuming per episode
  {default: 60, prepare: 1440, pretrain: 1440, fit_head: 720, "fit_head@bct_*": 10, evaluate: 1440,
   evaluate_image_free: 240, openx_prepare: 240, openx_pretrain: 1440, openx_finetune: 1440}
array_parallelism: 16   # at most this many tasks of one job array run at once (--array=0-N%16)
log_folder: slurm/logs/%j  # relative to the repository root or absolute; on a filesystem every node mounts
setup: []               # shell lines run on the node before each task, e.g. ["module load cuda/12.4"]
max_retries: 3          # how many time-outs a task is requeued after (preemptions do not count): 4 legs of 24 h
requeue: true           # #SBATCH --requeue: a preempted task goes back to the queue, then resumes
