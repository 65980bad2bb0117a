# The paper profile with Table 1's second training seed: `vkt profile paper-replicates`. The paper reports one
# training run per cell; these replicates (runs that differ in their seed alone, pooled in the tables) put
# training variance into each cell's interval, for about a third more pretraining GPU time (`vkt plan`).
# They are the default's (experiments/default.yaml), which experiments/paper.yaml drops: keep the two the same.
overrides: paper
profile: paper-replicates
pretrain:
  runs:
    vkt_general: {seeds: [0, 1]}
    bct_general: {seeds: [0, 1]}
    vkt_specialized_aloha: {seeds: [0, 1]}
    bct_specialized_aloha: {seeds: [0, 1]}
    vkt_specialized_metaworld: {seeds: [0, 1]}
    bct_specialized_metaworld: {seeds: [0, 1]}
    vkt_specialized_calvin: {seeds: [0, 1]}
    bct_specialized_calvin: {seeds: [0, 1]}
image_free: {seeds: [0, 1]}
