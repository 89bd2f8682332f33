# Issue 18's comparison, the off-policy half: SAC, TD3 and TQC with their configs' settings (configs/sac.yaml,
# td3.yaml, tqc.yaml: first settings, untuned) for 400,000 env steps each, three seeds, on the analytic backend
# in vector mode. A checkpoint every 50,000 steps is kept, so the suite can be evaluated along each run
# (scripts/compare_algorithms.py: time to quality, and the held-out tasks). The PPO half: ppo_comparison.yaml.
#
#   python scripts/sweep.py configs/sweeps/offpolicy_comparison.yaml --max-concurrent 2 --cpus-per-trial 1
#
# Each trial's final evaluation is the default suite (the paper's two cases + 50 tasks, seed 2024).
base: ../sac.yaml
set:
  train.total_timesteps: 400000
  train.checkpoint_freq: 50000
  train.keep_checkpoints: 100
  eval.freq: 100000
  eval.final_baselines: []
  eval.final_plots: false
variants:
  sac: {}
  td3: {train.algo: td3}
  tqc: {train.algo: tqc}
seeds: [0, 1, 2]
