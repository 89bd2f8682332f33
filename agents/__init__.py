"""Trackers for the sph4 straight-path task and the learning around them, in data-flow order.

* :mod:`agents.trackers`: every classical tracker behind one batched interface (``geometric``, ``clik``,
  ``paper_ik``, ``paper_ik_servo``; :func:`~agents.trackers.make_tracker` by name).
* The policy's input: :mod:`agents.policy.features` (extra inputs), :mod:`agents.policy.residual` (a residual policy on a
  tracker), :mod:`agents.policy.input` (the two chained, as training and evaluation both build them).
* Learning: :mod:`agents.training.sb3` (stable-baselines3 glue), :mod:`agents.training.algorithms` (PPO, SAC, TD3, TQC),
  :mod:`agents.training.imitation` (BC, DAgger), :mod:`agents.training` (``train(config, out)``).
* Measuring: :mod:`agents.evaluation` (``evaluate(models, baselines, ...)``) and :mod:`agents.sweeps`
  (configurations × seeds on Ray Tune, with the statistics).
* :mod:`agents.support.errors`, :mod:`agents.support.cli` and :mod:`agents.support.progress`: what a user's mistake raises, how the
  scripts report it, and how long jobs show progress.

The import name ``agents`` is also that of other projects (the OpenAI Agents SDK, any local ``agents/``
package): use a virtual environment of its own for this project.
"""
