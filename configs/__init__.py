"""The training recipes, as package data: this folder is the package ``agents.configs`` in the wheel.

A recipe is read by name (``agents.training.load_config("ppo_mujoco")``, ``sph4-train --config ppo_mujoco``) or by
path (``configs/ppo_mujoco.yaml`` in a checkout); :func:`agents.support.shipped.recipe_path` finds the file and
:func:`agents.support.shipped.recipes` lists them. Nothing here is code.
"""
