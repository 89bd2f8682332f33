# The reward's singular weight, measured: the default recipe (configs/ppo.yaml: DAgger of the CLIK expert, then
# PPO) with env.reward_weights.singular at 0, 1 (the default), 4 and 16, three seeds each, on the analytic backend.
#
#   python scripts/sweep.py configs/sweeps/singular_weight.yaml --max-concurrent 1   # sweeps/singular_weight/
#
# Each trial's final evaluation is the default suite (the paper's two cases + 50 tasks, seed 2024) and reports the
# singular margin beside deviation and return (median_min_singular_distance, episodes_inside_margin,
# inside_margin_fraction, singular_penalty: agents/evaluation/episodes.py). The returns of different weights are
# different rewards: compare them on deviation and margin, and each on its own return.
base: ../ppo.yaml
set:
  eval.final_baselines: []
  eval.final_plots: false
variants:
  singular-0: {env.reward_weights.singular: 0.0}
  singular-1: {}
  singular-4: {env.reward_weights.singular: 4.0}
  singular-16: {env.reward_weights.singular: 16.0}
seeds: [0, 1, 2]
