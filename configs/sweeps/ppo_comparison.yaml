# Issue 18's comparison, the PPO half: PPO from scratch and the default recipe (DAgger of the CLIK expert, then
# PPO; configs/ppo.yaml), three seeds each, on the analytic backend in vector mode, with a checkpoint every
# 500,000 env steps kept so the suite can be evaluated along each run (scripts/compare_algorithms.py). Run it as the
# off-policy half is (offpolicy_comparison.yaml), so every trial has one CPU:
#
#   python scripts/sweep.py configs/sweeps/ppo_comparison.yaml --max-concurrent 2 --cpus-per-trial 1
#
# Each trial's final evaluation is the default suite (the paper's two cases + 50 tasks, seed 2024).
base: ../ppo.yaml
set:
  train.checkpoint_freq: 500000
  train.keep_checkpoints: 100
  eval.final_baselines: []
  eval.final_plots: false
variants:
  ppo: {bc.enabled: false, dagger.enabled: false}
  ppo-dagger-clik: {}
seeds: [0, 1, 2]
