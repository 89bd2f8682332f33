# rl-zoo3 hyperparameters (rl_zoo3.train -conf): TQC + HER on Sph4StraightPath-v0 in goal mode (observation_mode
# "goal": a Dict observation, HerReplayBuffer relabelling through the env's compute_reward), analytic backend.
# The translation of configs/tqc_her.yaml, key for key (the comments name each key's source); goal mode is set by
# env_kwargs below (rl-zoo3 2.9 reads env_kwargs from the hyperparameters; --env-kwargs on the command line
# replaces that whole mapping). Run (installed, the file ships as the recipe "zoo/tqc"):
#   python -m rl_zoo3.train --algo tqc --env Sph4StraightPath-v0 --gym-packages sph4_env \
#     -conf "$(python -c "from agents.support.shipped import recipe_path; print(recipe_path('zoo/tqc'))")" \
#     --seed 0 --device cpu --num-threads 2 --eval-freq 100000 --eval-episodes 10
# First settings, not tuned (as tqc_her.yaml). Units: s, mm, rad.

Sph4StraightPath-v0:
  n_timesteps: !!float 1e6        # train.total_timesteps
  policy: MultiInputPolicy        # offpolicy.her: the Dict observation (agents/training/run.py: _build_off_policy)
  n_envs: 16                      # train.n_envs
  # offpolicy section (sb3_contrib.TQC)
  learning_rate: !!float 3e-4     # offpolicy.learning_rate (constant)
  buffer_size: 300000             # offpolicy.buffer_size, transitions
  learning_starts: 10000          # offpolicy.learning_starts: env steps of random actions before the first update
  batch_size: 256                 # offpolicy.batch_size
  tau: 0.005                      # offpolicy.tau
  gamma: 0.99                     # offpolicy.gamma
  train_freq: 1                   # offpolicy.train_freq (env steps per sub-env)
  gradient_steps: 2               # offpolicy.gradient_steps
  ent_coef: auto                  # offpolicy.ent_coef null = "auto"
  target_entropy: auto            # offpolicy.target_entropy null = "auto" = -dim(action) = -4
  top_quantiles_to_drop_per_net: 2   # offpolicy.top_quantiles_to_drop_per_net
  # offpolicy.her, her_n_sampled_goal, her_goal_selection_strategy
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(n_sampled_goal=4, goal_selection_strategy='future')"
  # policy.net_arch [256, 256], activation relu, log_std_init; offpolicy.n_quantiles (TQC's critics: 2, the default)
  policy_kwargs: "dict(net_arch=[256, 256], activation_fn=nn.ReLU, log_std_init=-0.5, n_quantiles=25)"
  # normalize section (VecNormalize; gamma = offpolicy.gamma, added by the zoo): only the "observation" key, the goals
  # stay in the units compute_reward reads (agents.training.envs._normalize); raw rewards into the replay buffer
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=10.0, clip_reward=10.0, norm_obs_keys=['observation'])"
  # policy.fine_features_mm 0, joint_features / null_features false: goal mode has no extra inputs (no env_wrapper)
  # env section + goal mode, as train.py builds the training envs; the env's own defaults differ (deviation weight
  # 0.1, success 20, trackable_only false), so every key is written out
  env_kwargs:
    observation_mode: goal        # offpolicy.her: the goal-conditioned Dict observation
    backend: analytic             # env.backend
    max_episode_steps: 200        # env.max_episode_steps (gymnasium.make's keyword)
    control_period: 0.05          # env.control_period, s
    joint_speeds: [1.5707963267948966, 200.0, 1.5707963267948966, 200.0]   # env.joint_speeds: rad/s, mm/s (90 deg/s)
    success_tolerance: 1.0        # train.success_tolerance, mm (env.success_tolerance 2.0 is the benchmark's)
    reward_weights:               # env.reward_weights (sph4_env.reward.RewardWeights)
      deviation: 1.0
      singular: 1.0
      limit: 1.0
      action: 0.01
      progress: 200.0
      success: 100.0
      singular_margin: 0.05
      limit_margin: 0.02
    task_distribution:            # env.task_distribution (sph4_env.tasks.TaskDistribution)
      lower: null
      upper: null
      min_length_mm: 50.0
      n_div: 20
      max_tries: 1000
      trackable_only: true
    action_mode: joints           # env.action_mode (joints: joint-velocity fractions; task: sph4_env/task_space.py)
