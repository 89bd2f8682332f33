"""Trackers for the sph4 straight-path task and the learning around them, in wings in data-flow order.

* :mod:`agents.trackers`: every classical tracker behind one batched interface (``geometric``, ``clik``,
  ``paper_ik``, ``paper_ik_servo``, ...; :func:`~agents.trackers.make_tracker` by name).
* :mod:`agents.policy`: the policy's input, as training and evaluation both build it: extra inputs
  (:mod:`~agents.policy.features`), a residual policy on a tracker (:mod:`~agents.policy.residual`), the two chained
  with the history (:mod:`~agents.policy.input`).
* :mod:`agents.training`: learning: the config (:mod:`~agents.training.config`), the algorithms (PPO, SAC, TD3,
  TQC: :mod:`~agents.training.algorithms`), the stable-baselines3 glue (:mod:`~agents.training.sb3`), BC and DAgger
  (:mod:`~agents.training.imitation`), ``train(config, out)`` (:mod:`~agents.training.run`); and the DAgger job of
  ``paper_ik_learned``'s adaptation module (:mod:`~agents.training.adaptation`).
* Measuring: :mod:`agents.evaluation` (``evaluate(models, baselines, ...)``) and :mod:`agents.sweeps`
  (configurations × seeds on Ray Tune, with the statistics).
* :mod:`agents.ecosystem`: the adapters to rl-zoo3, Ray RLlib and Minari.
* :mod:`agents.commands`: the console scripts' mains.
* :mod:`agents.support`: what every wing shares: what a user's mistake raises (:mod:`~agents.support.errors`), how
  the commands report it (:mod:`~agents.support.cli`), how long jobs show progress (:mod:`~agents.support.progress`),
  the shipped recipes and models by name (:mod:`~agents.support.shipped`), and a package's names loaded on first
  use (:mod:`~agents.support.lazy`).

Nothing is imported here; each wing's package says what it holds and why it is one.

The import name ``agents`` is also that of other projects (the OpenAI Agents SDK, any local ``agents/``
package): use a virtual environment of its own for this project.
"""
