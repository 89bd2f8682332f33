# SAC + HER on Sph4StraightPath-v0 in goal mode (observation_mode "goal": HerReplayBuffer relabels
# through the env's compute_reward), analytic backend (python scripts/train.py --config configs/sac_her.yaml).
# As configs/sac.yaml but for offpolicy.her and what goal mode leaves out (policy features). First
# settings, not tuned. Units: s, mm, rad.

env:                              # keywords of Sph4StraightPath-v0 (see sph4_env/env.py)
  backend: analytic
  max_episode_steps: 200          # 10 s at the control period
  control_period: 0.05            # s
  joint_speeds: [1.5707963267948966, 200.0, 1.5707963267948966, 200.0]   # rad/s, mm/s, rad/s, mm/s (90 deg/s)
  success_tolerance: 2.0          # mm (the benchmark's: validation and the final report use it)
  reward_weights:                 # sph4_env.reward.RewardWeights
    deviation: 1.0                # per mm from the segment, per step (why these weights: docs/experiments.md)
    singular: 1.0
    limit: 1.0
    action: 0.01
    progress: 200.0               # over the whole segment
    success: 100.0
    singular_margin: 0.05
    limit_margin: 0.02
  task_distribution:              # sph4_env.tasks.TaskDistribution
    lower: null                   # [deg, mm, deg, mm]; null = the arm's limits
    upper: null
    min_length_mm: 50.0
    n_div: 20
    max_tries: 1000
    trackable_only: true          # no task whose segment leaves the start branch's reach (~3 % of draws)
  mujoco_options: null            # backend mujoco: timestep and sph4_env.backends.mujoco.MujocoParams fields; null = defaults
  plant_distribution: null        # backend mujoco: a plant drawn per episode (sph4_env.plants.PlantDistribution fields, as in configs/adaptation/mujoco.yaml); null = the design
  action_mode: joints             # joints: joint-velocity fractions (4,) | task: line speed and q2 rate (2,), mapped by the closed-form IK (sph4_env/task_space.py)

ppo:                              # not read (train.algo: sac)
  learning_rate: 1.0e-4           # fine-tuning the clone
  n_steps: 32                     # per env: a rollout is n_steps * n_envs = 8192 steps
  batch_size: 2048
  n_epochs: 3
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  clip_range_vf: null
  normalize_advantage: true
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.03                 # stops an update's epochs early
  learning_rate_final: 3.0e-5     # linear decay of learning_rate to this value; null = constant

offpolicy:                        # stable_baselines3 SAC / TD3, sb3_contrib TQC (each reads the keys it knows)
  learning_rate: 3.0e-4
  buffer_size: 300000             # transitions; a checkpoint holds a copy
  learning_starts: 10000          # env steps of random actions before the first update
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 2               # per update (train_freq env steps per sub-env)
  ent_coef: null                  # SAC, TQC: null = "auto"
  target_entropy: null            # SAC, TQC: the entropy "auto" tunes to (nats); null = -dim(action) = -4
  n_quantiles: 25
  top_quantiles_to_drop_per_net: 2
  action_noise_std: 0.1           # TD3: Gaussian exploration noise, in units of the action range
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  her: true                       # goal mode + HerReplayBuffer (MultiInputPolicy)
  her_n_sampled_goal: 4           # relabelled goals per real one
  her_goal_selection_strategy: future   # future | final | episode

policy:                           # MlpPolicy: separate actor and critic MLPs
  net_arch: [256, 256]
  vf_net_arch: null                # the critic's hidden layers; null = net_arch
  activation: relu
  log_std_init: -0.5
  log_std_final: null             # PPO's log_std ceiling: not for off-policy algorithms
  ortho_init: true
  fine_features_mm: 0.0           # goal mode: the env's own observation only
  joint_features: false
  null_features: false
  residual: null                  # residual learning on an expert (agents.policy.residual: paper_ik); null = off
  residual_scale: 0.25             # the residual's share of the full action range per joint
  history: 1                      # memory: the policy sees the last `history` steps' inputs (VecFrameStack); 1 = the present only

normalize:                        # VecNormalize (gamma = ppo.gamma)
  norm_obs: true
  norm_reward: false              # off-policy: raw rewards into the replay buffer
  clip_obs: 10.0
  clip_reward: 10.0

train:
  algo: sac                       # ppo | sac | td3 | tqc (agents/training/algorithms.py)
  total_timesteps: 1000000
  n_envs: 16
  seed: 0
  device: cpu
  torch_threads: 2                # torch.set_num_threads (the update runs alone on both cores)
  subproc: false                  # MuJoCo only: SubprocVecEnv
  success_tolerance: 1.0          # mm, the training envs' success ball: a margin inside the 2 mm benchmark (null = env's)
  checkpoint_freq: 200000         # env steps
  keep_checkpoints: 1             # each holds the replay buffer
  log_interval: 10                # rollouts between log dumps
  progress_bar: true
  verbose: 1
  plant_variants: null            # MuJoCo domain randomisation: [mujoco_options, ...], sub-env k on plant k mod len; null = one plant

eval:
  freq: 100000                    # env steps between validations
  n_tasks: 10                     # validation tasks (sampled once with eval.seed)
  seed: 7
  final: true                     # the evaluation report into <run>/eval at the end
  final_n_tasks: 50
  final_seed: 2024
  final_baselines: [geometric, clik, paper_ik]
  final_plots: true
  final_scores: true              # the normalized score: random actions and paper_ik_optimal on the final tasks (agents.evaluation.scores)

bc:                               # behaviour cloning of an expert before PPO (--no-imitation: off)
  enabled: false
  expert: clik                    # clik (projection-reference DLS) | geometric (the paper's IK closed loop) | plan (its open-loop plan)
  n_envs: 256                     # sub-envs of the native vector env that demonstrations and DAgger run on
  n_episodes: 800                 # expert episodes (~60 k transitions)
  seed: 100
  epochs: 20
  batch_size: 1024
  learning_rate: 1.0e-3
  loss: mse                       # mse (mean action) | nll (log-likelihood, fits log_std too)
  log_std_floor: -2.3             # log(0.1)
  clik_null_gain: 2.0             # the CLIK expert's null-space gain k0 (s) and joint-centring weight (agents/trackers/clik/;
  clik_limit_weight: 5.0          # its defaults 0.5 and 1): keeps q2 and q4 off their stops
  value_epochs: 10
  value_learning_rate: 1.0e-3

dagger:                           # DAgger after BC (--no-imitation: off)
  enabled: false
  iterations: 6
  episodes_per_iteration: 300
  epochs: 5                       # BC epochs on the aggregate after each iteration
  final_epochs: 0                 # BC epochs on the whole aggregate after the last iteration
  beta: 0.3                       # probability of the expert's action, decaying linearly to 0
