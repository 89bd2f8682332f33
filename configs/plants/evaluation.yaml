# The plants every tracker is evaluated on (scripts/evaluate.py --plants configs/plants/evaluation.yaml).
# Each plant departs from the design its servos and gravity-sag model were made for (sph4_env.plants: the
# plant fields of MujocoParams). None of these is a plant of training: configs/ppo_mujoco_robust.yaml draws its
# plants from ranges around them (configs/plants/training.yaml), and these are fixed points off that pool.
- name: design
  mujoco_options: {}
- name: light-0.5
  mujoco_options: {plant_mass_scale: 0.5}
- name: heavy-1.5
  mujoco_options: {plant_mass_scale: 1.5}
- name: heavy-2
  mujoco_options: {plant_mass_scale: 2.0}
- name: payload-0.15
  mujoco_options: {payload_mass: 0.15}
- name: payload-0.3
  mujoco_options: {payload_mass: 0.3}
- name: lag-1.5
  mujoco_options: {plant_lag_scale: 1.5}
- name: lag-2
  mujoco_options: {plant_lag_scale: 2.0}
- name: friction-3
  mujoco_options: {plant_damping_scale: 3.0, plant_frictionloss: 0.01}
- name: heavy-1.5+lag-1.5
  mujoco_options: {plant_mass_scale: 1.5, plant_lag_scale: 1.5}
- name: payload-0.3+lag-2
  mujoco_options: {payload_mass: 0.3, plant_lag_scale: 2.0}
- name: heavy-2+payload-0.3+lag-2
  mujoco_options: {plant_mass_scale: 2.0, payload_mass: 0.3, plant_lag_scale: 2.0}
- name: light-0.5+friction-3
  mujoco_options: {plant_mass_scale: 0.5, plant_damping_scale: 3.0, plant_frictionloss: 0.01}
