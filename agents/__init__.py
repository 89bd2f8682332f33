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
  the shipped recipes and models by name (:mod:`~agents.support.shipped`), a package's names loaded on first
  use (:mod:`~agents.support.lazy`), and whose ``agents`` package this is (:mod:`~agents.support.identity`).

Nothing of the wings is imported here; each wing's package says what it holds and why it is one.

The import name ``agents`` is also that of other projects (the OpenAI Agents SDK, any local ``agents/``
package): use a virtual environment of its own for this project. This package marks itself
(``__distribution__``) and warns when its folder holds another distribution's files; each wing refuses to load under
another's ``agents`` (:mod:`agents.support.identity`).
"""

import os as _os
import warnings as _warnings

#: Whose package this is (:func:`agents.support.identity.require_own_package` reads it).
__distribution__ = "sph4-env"


def _warn_of_neighbours() -> None:
    """Warn (once, at import) if this package's folder holds entries of another distribution, whose own
    ``agents/__init__.py`` this file has replaced: its users' ``import agents`` now gets this package."""
    from agents.support.identity import foreign_entries, other_distributions

    foreign = foreign_entries(_os.path.dirname(__file__))
    if foreign:
        others = other_distributions()
        _warnings.warn(
            f"the folder of the import package 'agents' ({_os.path.dirname(__file__)}) also holds {len(foreign)} "
            f"entries that are not sph4-env's ({', '.join(foreign[:4])}{', ...' if len(foreign) > 4 else ''}), of "
            f"{', '.join(others) if others else 'another project'}: both install 'agents/__init__.py' and this one, "
            "sph4-env's, replaced the other's, whose 'import agents' now gets sph4-env. Install them in separate "
            "virtual environments", stacklevel=2)


_warn_of_neighbours()
