env:
  backend: analytic
  max_episode_steps: 200
  control_period: 0.05
  joint_speeds:
  - 1.5707963267948966
  - 200.0
  - 1.5707963267948966
  - 200.0
  success_tolerance: 2.0
  reward_weights:
    deviation: 1.0
    singular: 1.0
    limit: 1.0
    action: 0.01
    progress: 200.0
    success: 100.0
    singular_margin: 0.05
    limit_margin: 0.02
  task_distribution:
    lower: null
    upper: null
    min_length_mm: 50.0
    n_div: 20
    max_tries: 1000
    trackable_only: true
  mujoco_options: null
  plant_distribution: null
  action_mode: task
ppo:
  learning_rate: 0.0003
  n_steps: 32
  batch_size: 2048
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  clip_range_vf: null
  normalize_advantage: true
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.03
  learning_rate_final: 3.0e-05
offpolicy:
  learning_rate: 0.0003
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: null
  target_entropy: null
  n_quantiles: 25
  top_quantiles_to_drop_per_net: 2
  action_noise_std: 0.1
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  her: false
  her_n_sampled_goal: 4
  her_goal_selection_strategy: future
policy:
  net_arch:
  - 128
  - 128
  vf_net_arch: null
  activation: tanh
  log_std_init: -0.5
  log_std_final: -3.5
  ortho_init: true
  fine_features_mm: 20.0
  joint_features: true
  null_features: true
  residual: null
  residual_scale: 0.25
  history: 1
normalize:
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
  clip_reward: 10.0
train:
  algo: ppo
  total_timesteps: 2000000
  n_envs: 256
  seed: 0
  device: cpu
  torch_threads: 2
  subproc: false
  success_tolerance: 1.0
  checkpoint_freq: 1000000
  keep_checkpoints: 2
  log_interval: 10
  progress_bar: false
  verbose: 1
  plant_variants: null
eval:
  freq: 500000
  n_tasks: 10
  seed: 7
  final: false
  final_n_tasks: 50
  final_seed: 2024
  final_baselines:
  - paper_ik
  - paper_ik_safe
  final_plots: true
bc:
  enabled: false
  expert: clik
  n_envs: 256
  n_episodes: 800
  seed: 100
  epochs: 10
  batch_size: 1024
  learning_rate: 0.001
  loss: mse
  log_std_floor: -2.3
  clik_null_gain: 2.0
  clik_limit_weight: 5.0
  value_epochs: 10
  value_learning_rate: 0.001
dagger:
  enabled: false
  iterations: 5
  episodes_per_iteration: 360
  epochs: 2
  final_epochs: 0
  beta: 0.3
