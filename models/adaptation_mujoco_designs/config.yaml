env:
  backend: mujoco
  max_episode_steps: 200
  control_period: 0.05
  joint_speeds:
  - 1.5707963267948966
  - 200.0
  - 1.5707963267948966
  - 200.0
  success_tolerance: 2.0
  task_distribution:
    lower: null
    upper: null
    min_length_mm: 50.0
    n_div: 20
    max_tries: 1000
    trackable_only: true
  mujoco_options: null
  plant_distribution:
    ranges:
      plant_mass_scale:
      - 0.4
      - 2.4
      payload_mass:
      - 0.0
      - 0.36
      plant_lag_scale:
      - 0.8
      - 2.4
      plant_damping_scale:
      - 0.7
      - 3.6
      plant_frictionloss:
      - 0.0
      - 0.012
      encoder_noise_deg:
      - 0.0
      - 0.05
      encoder_noise_mm:
      - 0.0
      - 0.1
      observation_delay:
      - 0
      - 1
    pool: 256
    seed: 0
    design_probability: 0.3
history: 8
hidden:
- 256
- 256
- 256
activation: relu
n_envs: 256
rounds: 3
steps_per_round: 1000
epochs: 20
batch_size: 1024
learning_rate: 0.001
validation_fraction: 0.1
seed: 0
torch_threads: 2
check_quantile: 0.99
design_distribution:
  ranges:
    servo_lag:
    - 0.0125
    - 0.0625
    turret_mass:
    - 1.0
    - 3.6
    carriage_mass:
    - 0.5
    - 1.8
    arm_mass:
    - 0.25
    - 0.9
    rod_mass:
    - 0.15
    - 0.54
    force_margin:
    - 1.8
    - 3.5
  designs: 32
  seed: 0
  design_probability: 0.2
