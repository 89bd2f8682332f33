# An Optuna search (Ray Tune's OptunaSearch; each sampled configuration trained on every seed, Optuna told its
# mean) over the analytic residual recipe's two main knobs.
#
#   python scripts/sweep.py configs/sweeps/search_residual.yaml
base: ../ppo_residual.yaml
set:
  eval.final_baselines: []
  eval.final_plots: false
search:
  policy.residual_scale: {loguniform: [0.03, 0.3]}
  env.reward_weights.deviation: {uniform: [1.0, 10.0]}
num_samples: 8
metric: mean_deviation_mm
mode: min
seeds: [0, 1, 2]
