# Issue 35: the default recipe under 3 minutes. The recipe before (6.5 M PPO steps after BC 20 epochs and
# DAgger 6 rounds of 300 episodes, 5 epochs a round), the same with 6.0 M PPO steps, and the recipe now
# (configs/ppo.yaml: 6.0 M steps after BC 10 epochs and DAgger 5 rounds of 360 episodes, 2 epochs a round),
# five seeds each, on the analytic backend.
#
#   python scripts/sweep.py configs/sweeps/recipe_minutes.yaml --max-concurrent 2   # sweeps/recipe_minutes/
#
# docs/sweeps/recipe_minutes.md is its report (run two trials at a time, one torch thread each, against the
# base of that day, where the variants were named default / steps-6.0M / lean-6.0M).
base: ../ppo.yaml
set:
  eval.final_baselines: []
  eval.final_plots: false
variants:
  recipe-6.5M: {train.total_timesteps: 6500000, bc.epochs: 20, dagger.iterations: 6, dagger.episodes_per_iteration: 300, dagger.epochs: 5}
  steps-6.0M: {bc.epochs: 20, dagger.iterations: 6, dagger.episodes_per_iteration: 300, dagger.epochs: 5}
  lean-6.0M: {}
seeds: [0, 1, 2, 3, 4]
