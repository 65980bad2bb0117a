# The paper profile with Table 1's second training seed: `vkt profile paper-replicates`. The paper reports one
# training run per cell; these replicates (runs that differ in their seed alone, pooled in the tables) put
# training variance into each cell's interval, for about a third more pretraining GPU time (`vkt plan`).
# They are the default's (experiments/default.yaml), which experiments/paper.yaml drops: keep the two the same.
overrides: paper
profile: paper-replicates
pretrain:
  runs:
    vkt_general-seed1: {variant: vkt, envs: [aloha, metaworld, calvin], seed: 1}
    bct_general-seed1: {variant: bct, envs: [aloha, metaworld, calvin], seed: 1}
    vkt_specialized_aloha-seed1: {variant: vkt, envs: [aloha], seed: 1}
    bct_specialized_aloha-seed1: {variant: bct, envs: [aloha], seed: 1}
    vkt_specialized_metaworld-seed1: {variant: vkt, envs: [metaworld], seed: 1}
    bct_specialized_metaworld-seed1: {variant: bct, envs: [metaworld], seed: 1}
    vkt_specialized_calvin-seed1: {variant: vkt, envs: [calvin], seed: 1}
    bct_specialized_calvin-seed1: {variant: bct, envs: [calvin], seed: 1}
policies:
  vkt_general-aloha-seed1: {backbone: vkt_general-seed1, env: aloha}
  vkt_general-metaworld-seed1: {backbone: vkt_general-seed1, env: metaworld}
  vkt_general-calvin-seed1: {backbone: vkt_general-seed1, env: calvin}
  bct_general-aloha-seed1: {backbone: bct_general-seed1, env: aloha}
  bct_general-metaworld-seed1: {backbone: bct_general-seed1, env: metaworld}
  bct_general-calvin-seed1: {backbone: bct_general-seed1, env: calvin}
  vkt_specialized-aloha-seed1: {backbone: vkt_specialized_aloha-seed1, env: aloha}
  bct_specialized-aloha-seed1: {backbone: bct_specialized_aloha-seed1, env: aloha}
  vkt_specialized-metaworld-seed1: {backbone: vkt_specialized_metaworld-seed1, env: metaworld}
  bct_specialized-metaworld-seed1: {backbone: bct_specialized_metaworld-seed1, env: metaworld}
  vkt_specialized-calvin-seed1: {backbone: vkt_specialized_calvin-seed1, env: calvin}
  bct_specialized-calvin-seed1: {backbone: bct_specialized_calvin-seed1, env: calvin}
image_free: {seeds: [0, 1]}
