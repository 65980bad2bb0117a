# Positive controls (`vkt control ENV`, benchmarks/closed_loop.py ENV): one task per environment, enough expert
# demonstrations, VKT+head and BCT pretrained on them through the pipeline's stages (everything not set here is
# params.yaml's), evaluated with the image-free reference and the expert on never-demonstrated seeds.
# target: the success rate the better learned policy should reach on 2 CPU cores in about 15 minutes.
# validation_demos: held-out demonstrations of the task (validation seeds), where every policy's held-out action L1
# is measured beside its success (control.json: held_out_l1_<method>).
metaworld:
  task: push            # its goal moves with the seed, so the policy has to look
  demos: 30
  episodes: 20
  pretrain_steps: 5000  # with 1500 (and head 600): BCT 10%, VKT 15% at lr 0.0005, fitting even the demonstrated
  #                       seeds poorly; BCT 15%, VKT 20% at params.yaml's lr 0.002
  head_steps: 1500
  max_steps: 150
  target: 0.8
  validation_demos: 10
kuka:
  task: cup_into_blue_box
  demos: 150            # with 30 or 150, BCT replays demonstrated layouts (5/5) but places none of 20 new ones
  episodes: 20
  pretrain_steps: 3000
  head_steps: 1000
  protocol: environment
  target: 0.7
  validation_demos: 10
calvin:
  task: open_drawer     # needs no vision (the image-free reference succeeds too); lift_red_block_table: 0 for all
  recording: per_task   # expert demonstrations of the one subtask, not play
  record_options: {instructions: training}  # evaluation keeps the held-out phrasings
  demos: 30
  episodes: 20
  pretrain_steps: 1500
  head_steps: 600
  target: 0.7
  validation_demos: 10
aloha:
  task: transfer_cube
  demos: 30
  episodes: 20
  pretrain_steps: 1500
  head_steps: 600
  target: 0.3
  validation_demos: 10
