# Design variants, each with off-design plants on top (scripts/evaluate.py --plants configs/plants/designs.yaml):
# the second evaluation set of issue 36. A design field (servo_lag, the part masses, damping, force_margin, the
# timestep) is what a controller knows: the env's gains and the design-model trackers follow it. A plant field
# (sph4_env.plants: plant_*, payload_mass) is what the real arm differs by. The design is servo_lag 0.025 s, parts
# turret 2.0 / carriage 1.0 / arm 0.5 / rod 0.3 kg, timestep 0.01 s; servos re-tuned for 0.6x the lag need a
# 5 ms timestep (servo_lag >= 2 x timestep). No entry is a training point: the learned trackers were trained on the
# design's fields only (configs/adaptation/mujoco.yaml draws plant fields, never design ones).
- name: lag-0.6
  mujoco_options: {servo_lag: 0.015, timestep: 0.005}
- name: lag-0.6+heavy-1.5
  mujoco_options: {servo_lag: 0.015, timestep: 0.005, plant_mass_scale: 1.5}
- name: lag-1.5
  mujoco_options: {servo_lag: 0.0375}
- name: lag-1.5+payload-0.3
  mujoco_options: {servo_lag: 0.0375, payload_mass: 0.3}
- name: lag-2
  mujoco_options: {servo_lag: 0.05}
- name: lag-2+heavy-1.5
  mujoco_options: {servo_lag: 0.05, plant_mass_scale: 1.5}
- name: lag-2+plant-lag-1.5
  mujoco_options: {servo_lag: 0.05, plant_lag_scale: 1.5}
- name: light-design-0.6
  mujoco_options: {turret_mass: 1.2, carriage_mass: 0.6, arm_mass: 0.3, rod_mass: 0.18}
- name: light-design-0.6+payload-0.15
  mujoco_options: {turret_mass: 1.2, carriage_mass: 0.6, arm_mass: 0.3, rod_mass: 0.18, payload_mass: 0.15}
- name: heavy-design-1.6
  mujoco_options: {turret_mass: 3.2, carriage_mass: 1.6, arm_mass: 0.8, rod_mass: 0.48}
- name: heavy-design-1.6+lag-1.5+friction-3
  mujoco_options: {turret_mass: 3.2, carriage_mass: 1.6, arm_mass: 0.8, rod_mass: 0.48, plant_lag_scale: 1.5,
                   plant_damping_scale: 3.0, plant_frictionloss: 0.01}
- name: margin-2+heavy-1.5
  mujoco_options: {force_margin: 2.0, plant_mass_scale: 1.5}
