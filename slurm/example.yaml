# A Slurm cluster profile for `vkt sweep --cluster slurm/example.yaml` (slurm/README.md). Copy it to
# slurm/<yours>.yaml and set your cluster's partition, account and setup lines. Every field is optional; the
# defaults are in packages/pipeline/src/vkt_pipeline/cluster.py (ClusterProfile). The sizes below are for the paper
# profile (experiments/paper.yaml on experiments/default.yaml) on nodes with one 80 GB GPU per task, worked out
# from the counts and the paper's ~61 training samples/s on one GPU; none is measured on a cluster yet. Every time
# limit is at most 24 h (1440 min): a task that reaches it is requeued and resumes (pretraining and head fits from
# their last checkpoint, every 1000 steps; an evaluation from its finished runs and, within a run, from the episodes
# run_<k>.partial.pkl holds, written at least every 10 s), so a limit costs minutes, not the task.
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
  # a BCT policy's fit_head writes its policy.json (its heads were trained with the backbone): seconds, no GPU;
  # the image-free baseline fits and evaluates on CPU, and so do evaluations (the default 0)
  {default: 0, pretrain: 1, fit_head: 1, "fit_head@bct_*": 0, openx_pretrain: 1, openx_finetune: 1}
cpus_per_task:  # evaluate and evaluate_image_free: their worker processes (where the environment sets no eval_workers)
  {default: 4, prepare: 8, pretrain: 16, fit_head: 8, "fit_head@bct_*": 1, evaluate: 16, evaluate_image_free: 16,
   openx_prepare: 8, openx_pretrain: 16, openx_finetune: 8}
mem_gb: {default: 16, prepare: 32, pretrain: 128, fit_head: 64, "fit_head@bct_*": 8, evaluate: 64, openx_pretrain: 128,
         openx_finetune: 64}
timeout_min:  # minutes, each at most 1440
  # pretrain: 50000 steps x batch 96 = 4.8 M samples / 61 per s = 21.9 h: one leg, a requeued second where slower
  # fit_head (VKT): 20000 steps x 96 = 1.92 M samples through the frozen backbone (its forward pass, about a third
  #   of a training step: ~180 per s) = 3.0 h; BCT: seconds
  # evaluate: Meta-World 17 tasks x 25 episodes x 5 runs = 2125 episodes, Calvin 3 runs x 1000 sequences of up to 5
  #   subtasks; the image-free evaluations of these two took 3.7-3.9 h on 4 workers, so about 1 h on 16, and a
  #   policy's network adds its inference: up to 24 h a leg, requeued legs resume within the run
  # evaluate_image_free: the 3.7-3.9 h on 4 workers -> ~1 h on 16; 240 min leaves 4x
  # fit_image_free: 5000 steps of a 3-layer MLP on joints, minutes on CPU
  # prepare: the paper's demonstrations (Meta-World 17 x 100, Calvin 1000 per task) record for hours; resumes per
  #   episode
  # openx_pretrain: 20000 x 96 = 1.92 M / 61 per s = 8.7 h; openx_finetune: 5000 x 96 = 0.48 M / 61 per s = 2.2 h
  {default: 60, prepare: 1440, pretrain: 1440, fit_head: 360, "fit_head@bct_*": 10, evaluate: 1440,
   evaluate_image_free: 240, openx_prepare: 240, openx_pretrain: 720, openx_finetune: 240}
array_parallelism: 16   # at most this many tasks of one job array run at once (--array=0-N%16)
log_folder: slurm/logs/%j  # relative to the repository root or absolute; on a filesystem every node mounts
setup: []               # shell lines run on the node before each task, e.g. ["module load cuda/12.4"]
max_retries: 3          # how many time-outs a task is requeued after (preemptions do not count): 4 legs of 24 h
requeue: true           # #SBATCH --requeue: a preempted task goes back to the queue, then resumes
