"""The shipped models, as package data: this folder is the package ``agents.models`` in the wheel.

``agents.support.shipped.shipped_model("ppo_analytic")`` gives a model's zip (its ``vecnormalize.pkl`` and README
beside it), so ``sph4-evaluate --model ppo_analytic`` works from an installed package as ``--model
models/ppo_analytic/ppo_analytic.zip`` does in a checkout. Nothing here is code.
"""
