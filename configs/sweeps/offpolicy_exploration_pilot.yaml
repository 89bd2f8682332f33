# A pilot of the off-policy exploration noise (issue 18): the untuned settings keep SAC's entropy at SB3's target
# -dim(action) = -4 nats (ent_coef climbed to ~1 and the arm never left the start within 400 k steps, 4-8 % success)
# and TD3's noise at 0.1 of the action range (1 mm per step of q4), while the task asks for sub-millimetre
# steps (PPO's recipe caps its std at 0.03). One seed, 100,000 env steps each, lower noise throughout.
#
#   python scripts/sweep.py configs/sweeps/offpolicy_exploration_pilot.yaml --max-concurrent 2 --cpus-per-trial 1
#
# Run once and stopped early (2026-12-16, for the time the comparison needed): sac-entropy-10 at 92,800 steps
# (validation at 50 k: 0 of 10 tasks, 5.33 mm mean; rollout return -2,530), tqc-entropy-10 at 53,872 (0 of 10,
# 6.49 mm; -1,223); td3-noise-0.02 not started. Untuned SAC at 100 k: 0 of 10, 11.6 mm; return -2,118. Nothing
# here says the lower noise learns the task sooner.
base: ../sac.yaml
set:
  train.total_timesteps: 100000
  train.checkpoint_freq: 50000
  train.keep_checkpoints: 100
  eval.freq: 50000
  eval.final_baselines: []
  eval.final_plots: false
variants:
  sac-entropy-10: {offpolicy.target_entropy: -10.0}
  tqc-entropy-10: {train.algo: tqc, offpolicy.target_entropy: -10.0}
  td3-noise-0.02: {train.algo: td3, offpolicy.action_noise_std: 0.02, offpolicy.target_policy_noise: 0.05,
                   offpolicy.target_noise_clip: 0.1}
seeds: [0]
