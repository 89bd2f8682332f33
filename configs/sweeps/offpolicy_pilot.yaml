# Pilots of the off-policy settings (issue 18), one seed, 100,000 env steps each. The untuned settings
# (configs/sac.yaml: raw rewards into the replay buffer) left SAC at 4-8 % success after 400 k steps with its critic
# loss in the thousands: a wandering arm costs up to ~100 per step (1 per mm off the line), so the critic has to
# learn values of -10^4. Here the rewards are normalised as PPO's are (VecNormalize's running return scale; SB3
# stores raw rewards and normalises them when it samples), and the entropy target is lowered beside it (SB3's
# -dim(action) = -4 nats lets SAC's noise wander ~1 mm per step; PPO's recipe caps its std at 0.03).
#
#   python scripts/sweep.py configs/sweeps/offpolicy_pilot.yaml --max-concurrent 2 --cpus-per-trial 1
#
# Run once and stopped early (2026-12-16): normalised rewards make it far worse. sac-normalised finished its 100 k
# steps at 0 % success on the suite with a mean deviation of 100.9 mm (untuned SAC seeds 0, 1 at 100 k: 0 %, 10.8 and 14.5 mm);
# tqc-normalised (83 k steps) and sac-normalised-entropy-10 (51 k) validated at 100.9 and 123.6 mm at 50 k. The
# normalised rewards are ~1e-3 per step, so the entropy bonus outweighs the deviation penalty and the arm wanders.
base: ../sac.yaml
set:
  train.total_timesteps: 100000
  train.checkpoint_freq: 50000
  train.keep_checkpoints: 100
  eval.freq: 50000
  eval.final_baselines: []
  eval.final_plots: false
  normalize.norm_reward: true
variants:
  tqc-normalised: {train.algo: tqc}
  sac-normalised: {}
  sac-normalised-entropy-10: {offpolicy.target_entropy: -10.0}
  td3-normalised: {train.algo: td3}
seeds: [0]
