# The paper's reported numbers (VKT, CoRL 2024: its tables), as data: reports place ours beside them.
# Success rates in percent, Calvin in average length. "cited" baselines are numbers the paper quotes from others.
table1:  # main table: BCT vs VKT, specialized and general agents
  calvin:  {bct: {specialized: 1.36, general: 0.48}, vkt: {specialized: 1.58, general: 1.46}}
  rlbench: {bct: {specialized: 36.4, general: 24.3}, vkt: {specialized: 55.5, general: 61.7}}
  aloha:   {bct: {specialized: 60.7, general: 12.0}, vkt: {specialized: 63.3, general: 55.3}}
table_a1:  # general agent: full chain vs end effector only (the BCT row is the general BCT)
  calvin:  {bct: 0.48, full: 1.460, end_effector: 1.24}
  rlbench: {bct: 24, full: 55.5, end_effector: 54.1}
  aloha:   {bct: 12, full: 55.3, end_effector: 28}
table_a2:  # RLBench, specialized VKT
  rlbench: {single_view: 26.8, multi_view: 55.5}
table_a3:  # environment-specific methods, cited
  calvin:  {GCBC: 1.11}
  rlbench: {PerAct: 60.4}
  aloha:   {ACT: 76}
table_a4:  # RLBench per task
  tasks: [put_in_drawer, reach_drag, turn_tap, slide_blocks, open_drawer, money_in_safe, place_wine, sweep_to_pan,
          meat_off_grill, phone_on_base, lid_off_pan, close_microwave, close_box, ball_in_hoop, push_button,
          lift_block, close_jar]
  average: {peract_specialized: 60.4, bct_specialized: 36.4, vkt_specialized: 55.5, bct_general: 24.3, vkt_general: 61.7}
  peract_specialized: [60.4, 60.0, 64.8, 52.2, 68.0, 34.8, 10.0, 46.0, 40.4, 54.8, 87.2, 84.8, 71.6, 78.8, 80.8, 62.0, 24.4]
  bct_specialized:   [1.6, 77.6, 63.2, 12.0, 20.8, 44.8, 44.0, 5.6, 32.0, 37.6, 47.2, 93.6, 84.0, 33.6, 21.6, 0.0, 0.0]
  vkt_specialized:   [52.0, 88.8, 40.8, 22.4, 56.0, 76.8, 31.2, 48.0, 41.6, 68.0, 92.0, 64.0, 93.6, 85.6, 64.0, 8.8, 10.4]
  bct_general:       [0.0, 28.4, 68.8, 8.0, 8.6, 8.0, 4.0, 0.0, 21.6, 0.0, 52.0, 80.0, 76.8, 36.4, 20.0, 0.0, 0.0]
  vkt_general:       [48.8, 77.6, 45.6, 12.8, 73.6, 81.6, 89.6, 50.4, 33.6, 72.8, 98.4, 92.0, 84.8, 93.6, 69.6, 11.2, 12.8]
table_a5:  # Calvin: average length (std) and success at chain steps 1..5
  mcil_specialized: {average_length: 0.41, std: null, steps: [34.4, 5.8, 1.1, 0.2, 0.0], cited: true}
  gcbc_specialized: {average_length: 1.11, std: 0.3, steps: [64.7, 28.4, 12.2, 4.9, 1.3], cited: true}
  bct_specialized:  {average_length: 1.36, std: 0.06, steps: [63.2, 39.6, 18.6, 9.7, 4.9]}
  vkt_specialized:  {average_length: 1.58, std: 0.06, steps: [67.6, 44.3, 24.1, 14.5, 7.5]}
  bct_general:      {average_length: 0.48, std: 0.1, steps: [36.4, 8.6, 2.6, 0.4, 0.0]}
  vkt_general:      {average_length: 1.46, std: 0.08, steps: [64.9, 41.4, 22.3, 12.8, 6.4]}
real_robot:  # Kuka iiwa pick-and-place, 65 trials
  bct: 41.5
  vkt: 69.2
