# The adaptation module of paper_ik_learned for designs other than the default, as shipped in
# models/adaptation_mujoco_designs/ (python scripts/train_adaptation.py --config configs/adaptation/mujoco_designs.yaml
# --out models/adaptation_mujoco_designs; adaptation/mujoco is the default design's specialist): an MLP
# that infers the plant's sag, the two numbers (a, b) of agents/trackers/sag.py, from the last `history` control
# steps' servo errors and commands and from the design it runs on, fitted by DAgger on those privileged labels
# (agents/training/adaptation.py). The training domain is everything a user can set:
# - designs (what a controller knows; design_distribution): 32 drawn once from servos tuned for 0.5-2.5x the
#   default lag (the timestep 10 ms, or 5 ms where the lag needs it), each part 0.5-1.8x its default mass, a force
#   margin of 1.8-3.5; each field at the default with probability 0.2, a design whose slowest, most damped plant would
#   not build drawn again;
# - plants on each design (plant_distribution): parts 0.4-2.4x the design's mass, 0-0.36 kg at the tip, servos
#   0.8-2.4x the tuned lag, damping 0.7-3.6x, dry friction up to 1.2 % of the force limit, encoders up to 0.05 deg /
#   0.1 mm noisy and 0 or 1 step late; each field at the design's value with probability 0.3.
# A continuum none of configs/plants/evaluation.yaml's or designs.yaml's points is drawn from. Every key of
# agents.training.adaptation.AdaptationConfig is listed. Units: s, mm, rad, kg.

env:                              # keywords of the native vector env (Sph4StraightPathVectorEnv)
  backend: mujoco
  max_episode_steps: 200
  control_period: 0.05
  joint_speeds: [1.5707963267948966, 200.0, 1.5707963267948966, 200.0]
  success_tolerance: 2.0
  task_distribution: {lower: null, upper: null, min_length_mm: 50.0, n_div: 20, max_tries: 1000, trackable_only: true}
  mujoco_options: null
  plant_distribution:
    ranges:
      plant_mass_scale: [0.4, 2.4]
      payload_mass: [0.0, 0.36]      # kg at the tip
      plant_lag_scale: [0.8, 2.4]
      plant_damping_scale: [0.7, 3.6]
      plant_frictionloss: [0.0, 0.012]
      encoder_noise_deg: [0.0, 0.05]
      encoder_noise_mm: [0.0, 0.1]
      observation_delay: [0, 1]     # whole steps
    pool: 256                     # plants, drawn once with seed (shared out over the designs: 8 each, seed + design)
    seed: 0
    design_probability: 0.3      # each field stays the design's with this chance (corners of the box: no payload, tuned lag)
history: 8                        # control steps the estimator sees (400 ms)
hidden: [256, 256, 256]
activation: relu
n_envs: 256
rounds: 3                         # DAgger: the oracle drives round 0, the learned tracker the others
steps_per_round: 1000             # per sub-env: 256,000 samples a round
epochs: 20
batch_size: 1024
learning_rate: 1.0e-3
validation_fraction: 0.1
seed: 0
torch_threads: 2
check_quantile: 0.99              # the validity check's threshold: this quantile of the training episodes' largest measured deviation
design_distribution:              # agents.trackers.design_domain.DesignDistribution
  ranges:
    servo_lag: [0.0125, 0.0625]   # s: 0.5-2.5x the default 0.025
    turret_mass: [1.0, 3.6]       # kg: 0.5-1.8x each part's default
    carriage_mass: [0.5, 1.8]
    arm_mass: [0.25, 0.9]
    rod_mass: [0.15, 0.54]
    force_margin: [1.8, 3.5]
  designs: 32                     # drawn once with seed; 256 sub-envs give 8 to each
  seed: 0
  design_probability: 0.2
design_input: true                # the module is told the design (false: the ablation that infers it from the history)
