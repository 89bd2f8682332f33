# The MuJoCo recipe (configs/ppo_residual_mujoco.yaml: a residual PPO policy on the model-based expert
# paper_ik_servo, the recipe of models/ppo_mujoco/) beside the same residual on the kinematic expert paper_ik,
# which steers by the measured joints and knows nothing of the servos: what the expert's model buys the learned
# tracker. Five seeds each.
#
#   python scripts/sweep.py configs/sweeps/residual_mujoco.yaml --max-concurrent 2     # sweeps/residual_mujoco/
base: ../ppo_residual_mujoco.yaml
set:
  eval.final_baselines: []
  eval.final_plots: false
variants:
  on-paper_ik_servo: {}
  on-paper_ik: {policy.residual: paper_ik}
seeds: [0, 1, 2, 3, 4]
