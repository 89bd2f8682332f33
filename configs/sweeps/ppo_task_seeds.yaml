# Issue 38, item 4: seeds 0-2 of the task-space PPO recipe (configs/ppo_task.yaml, models/ppo_task/'s), analytic
# backend, one trial at a time as the main job runs (2 torch threads):
#
#   python scripts/sweep.py configs/sweeps/ppo_task_seeds.yaml --max-concurrent 1 --cpus-per-trial 2   # sweeps/ppo_task_seeds/
#
# Each trial's figures are its final evaluation (the default suite: the paper's two cases + 50 tasks, seed 2024);
# docs/sweeps/ppo_task_seeds.md is its report.
base: ../ppo_task.yaml
set:
  eval.final_baselines: []
  eval.final_plots: false
  train.progress_bar: false
seeds: [0, 1, 2]
