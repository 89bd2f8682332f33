# The adaptation module of paper_ik_learned, as shipped in models/adaptation_mujoco/
# (python scripts/train_adaptation.py --config configs/adaptation/mujoco.yaml --out models/adaptation_mujoco): an MLP
# that infers the plant's sag, the two numbers (a, b) of agents/trackers/sag.py, from the last `history` control
# steps' servo errors and commands, fitted by DAgger on those privileged labels (agents/training/adaptation.py). The
# plants are drawn per episode from ranges a little wider than configs/plants/evaluation.yaml's (parts 0.4-2.4x the
# design's mass, 0-0.36 kg at the tip, servos 0.8-2.4x the tuned lag, damping 0.7-3.6x, dry friction up to 1.2 % of
# the force limit; each field at the design's value with probability 0.3), a continuum none of the evaluation
# set's points is drawn from. Every key of agents.training.adaptation.AdaptationConfig is listed. Units: s, mm, rad, kg.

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
    pool: 256                     # plants, drawn once with seed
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
design_distribution: null         # this design only (configs/adaptation/mujoco_designs.yaml trains over a box of designs)
design_input: true                # with a design_distribution: the module is told the design
