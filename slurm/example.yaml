# A Slurm cluster profile for `vkt sweep --cluster slurm/example.yaml` (slurm/README.md). Copy it to
# slurm/<yours>.yaml and set your cluster's partition, account and setup lines. Every field is optional; the
# defaults are in packages/pipeline/src/vkt_pipeline/sweep.py (ClusterProfile). The sizes below are a starting
# point for the paper profile (experiments/paper.yaml) on nodes with one 80 GB GPU per task; they are not measured.
cluster: slurm
partition: gpu
account: null           # --account, where the cluster bills one
qos: null               # --qos
constraint: null        # --constraint, e.g. "a100|h100"
# The four resource fields take one value for every stage, or {default: ..., <stage>: ...} per stage (stages:
# prepare, pretrain, fit_head, evaluate, openx_prepare, openx_pretrain, openx_finetune, aggregate, report).
gpus_per_node:  # pretrain and openx_pretrain with more than 1: one DDP process per GPU
  {default: 0, pretrain: 1, fit_head: 1, openx_pretrain: 1, openx_finetune: 1}
cpus_per_task:  # evaluate: its worker processes (where the environment sets no eval_workers)
  {default: 4, prepare: 8, pretrain: 16, fit_head: 8, evaluate: 16, openx_prepare: 8, openx_pretrain: 16,
   openx_finetune: 8}
mem_gb: {default: 16, prepare: 32, pretrain: 128, fit_head: 64, evaluate: 64, openx_pretrain: 128, openx_finetune: 64}
timeout_min:  # minutes; a task that reaches its limit is requeued and resumes
  {default: 60, prepare: 1440, pretrain: 2880, fit_head: 720, evaluate: 1440, openx_prepare: 240,
   openx_pretrain: 2880, openx_finetune: 720}
array_parallelism: 16   # at most this many tasks of one stage's array run at once (--array=0-N%16)
log_folder: slurm/logs/%j  # relative to the repository root or absolute; on a filesystem every node mounts
setup: []               # shell lines run on the node before each task, e.g. ["module load cuda/12.4"]
max_retries: 3          # how many time-outs a task is requeued after (preemptions do not count)
requeue: true           # #SBATCH --requeue: a preempted task goes back to the queue, then resumes
