# The plants every tracker is evaluated on (scripts/evaluate.py --plants configs/plants/evaluation.yaml).
# Each plant departs from the design its servos and gravity-sag model were made for (sph4_env.plants: the
# plant fields of MujocoParams): parts 0.5-2x the design's mass, a payload of 0-0.3 kg at the tip, servos 1-2x
# slower than tuned, 3x the damping with dry friction, and combinations. None is a plant of training: the
# learned trackers draw theirs from ranges around these (configs/adaptation/mujoco.yaml), a continuum that
# holds none of these points.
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
