# A first look at the off-policy algorithms on the analytic backend, vector mode: SAC, TD3 and TQC with their
# configs' settings (configs/sac.yaml, td3.yaml, tqc.yaml: untuned) for 150,000 env steps each, three seeds.
# A short budget, not the "final quality" the comparison of issue 18 asks for: it says whether they learn at all.
#
#   python scripts/sweep.py configs/sweeps/offpolicy_first_look.yaml --max-concurrent 2 --cpus-per-trial 1
#
# Each trial's final evaluation is the default suite (the paper's two cases + 50 tasks, seed 2024).
base: ../sac.yaml
set:
  train.total_timesteps: 150000
  eval.freq: 50000
  eval.final_baselines: []
  eval.final_plots: false
variants:
  sac: {}
  td3: {train.algo: td3}
  tqc: {train.algo: tqc}
seeds: [0, 1, 2]
