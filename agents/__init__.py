"""Trackers for the sph4 straight-path task and the learning around them.

* Experts and baselines: :mod:`agents.geometric` (the paper's plan as an expert), :mod:`agents.clik`
  (closed-loop inverse kinematics).
* Learning: :mod:`agents.features` (the policy's extra inputs), :mod:`agents.sb3` (stable-baselines3 glue),
  :mod:`agents.imitation` (BC, DAgger), :mod:`agents.training` (``train(config, out)``) and
  :mod:`agents.evaluation` (``evaluate(models, baselines, ...)``).
* :mod:`agents.errors` and :mod:`agents.cli`: what a user's mistake raises, and how the scripts report it.

The import name ``agents`` is also the OpenAI Agents SDK's; the two cannot share an environment.
"""
