# rl-zoo3 hyperparameters (rl_zoo3.train -conf): PPO on Sph4StraightPath-v0, analytic backend, from scratch.
# The translation of configs/ppo_scratch.yaml, key for key (the comments name each key's source). The default run,
# configs/ppo.yaml, warm-starts PPO by behaviour cloning and DAgger of the CLIK expert (its bc and dagger sections)
# and then fine-tunes with lr 1e-4, n_steps 32 x 256 envs, batch 2048, 3 epochs: rl-zoo3 has no imitation stage,
# so its PPO is ppo_scratch.yaml, the imitation comparison's reference. What the zoo cannot express, and the
# commands: docs/ecosystem.md. Run (installed, the file ships as the recipe "zoo/ppo"):
#   python -m rl_zoo3.train --algo ppo --env Sph4StraightPath-v0 --gym-packages sph4_env \
#     -conf "$(python -c "from agents.support.shipped import recipe_path; print(recipe_path('zoo/ppo'))")" \
#     --seed 0 --device cpu --num-threads 1 --eval-freq 500000 --eval-episodes 10
# Units: s, mm, rad (the env keywords are the env's own).

Sph4StraightPath-v0:
  n_timesteps: !!float 14e6       # train.total_timesteps
  policy: MlpPolicy               # agents/training/run.py: build_model
  n_envs: 64                      # train.n_envs (the zoo's DummyVecEnv of gymnasium.make envs, not the native batched env)
  # ppo section (stable_baselines3.PPO)
  learning_rate: lin_3.0e-4       # ppo.learning_rate 3e-4, decaying linearly; the zoo's lin_ ends at 0, not at ppo.learning_rate_final 3e-5
  n_steps: 128                    # ppo.n_steps, per env: a rollout is 128 * 64 = 8192 steps
  batch_size: 1024                # ppo.batch_size
  n_epochs: 5                     # ppo.n_epochs
  gamma: 0.99                     # ppo.gamma (the zoo gives VecNormalize the same gamma)
  gae_lambda: 0.95                # ppo.gae_lambda
  clip_range: 0.2                 # ppo.clip_range (ppo.clip_range_vf null = SB3's default, left out: the zoo rejects null)
  normalize_advantage: true       # ppo.normalize_advantage
  ent_coef: 0.0                   # ppo.ent_coef
  vf_coef: 0.5                    # ppo.vf_coef
  max_grad_norm: 0.5              # ppo.max_grad_norm
  target_kl: 0.03                 # ppo.target_kl
  # normalize section (VecNormalize; gamma = ppo.gamma, added by the zoo)
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0, clip_reward=10.0)"
  # policy section: net_arch [128, 128] for actor and critic (vf_net_arch null), activation tanh, log_std_init, ortho_init
  policy_kwargs: "dict(net_arch=[128, 128], activation_fn=nn.Tanh, log_std_init=-0.5, ortho_init=True)"
  # policy.fine_features_mm, joint_features, null_features: the policy's extra inputs (agents/policy/features.py),
  # appended to every env's observation before VecNormalize, as agents.training.envs does
  env_wrapper:
    - agents.ecosystem.zoo.ZooPolicyFeatures:
        fine_features_mm: 20.0
        joint_features: true
        null_features: true
  # policy.log_std_init -> policy.log_std_final: the falling ceiling on log_std (agents/training/callbacks.py), over
  # train.total_timesteps (with -n the ceiling still falls over 14e6 steps unless total is changed here too)
  callback:
    - agents.training.callbacks.LogStdCeiling:
        init: -0.5
        final: -3.5
        total: 14000000
  # env section, as train.py builds the training envs (env_kwargs(cfg, training=True)); the env's own defaults
  # differ (deviation weight 0.1, success 20, trackable_only false), so every key is written out. The zoo's
  # evaluation env takes these too unless --eval-env-kwargs replaces them (the recipe validates at 2.0 mm).
  env_kwargs:
    backend: analytic             # env.backend
    max_episode_steps: 200        # env.max_episode_steps (gymnasium.make's keyword), 10 s at the control period
    control_period: 0.05          # env.control_period, s
    joint_speeds: [1.5707963267948966, 200.0, 1.5707963267948966, 200.0]   # env.joint_speeds: rad/s, mm/s (90 deg/s)
    success_tolerance: 1.5        # train.success_tolerance, mm: the training envs' success ball (env.success_tolerance 2.0 is the benchmark's)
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
