# The default recipe (configs/ppo.yaml: DAgger of the CLIK expert, then PPO) beside the same PPO without its
# expert (no BC, no DAgger), five seeds each, on the analytic backend.
#
#   python scripts/sweep.py configs/sweeps/recipes_analytic.yaml --max-concurrent 2   # sweeps/recipes_analytic/
#
# Each trial's final evaluation is the default suite (the paper's two cases + 50 tasks, seed 2024); the baselines
# are left out of it (they do not depend on the trial: evaluate.py reports them once).
base: ../ppo.yaml
set:
  eval.final_baselines: []
  eval.final_plots: false
variants:
  dagger-of-clik: {}
  from-scratch: {bc.enabled: false, dagger.enabled: false}
seeds: [0, 1, 2, 3, 4]
