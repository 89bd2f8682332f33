"""The project on the ecosystem's own tools: what rl-zoo3, Ray RLlib and Minari need of it (``docs/ecosystem.md``).

* :mod:`~agents.ecosystem.zoo`: what rl-zoo3's hyperparameter files (``configs/zoo/*.yaml``) name that is the
  project's own (the policy's extra inputs as a wrapper that takes YAML keywords); the ``zoo`` extra.
* :mod:`~agents.ecosystem.rllib`: an env creator for RLlib's EnvRunner processes; the ``rllib`` extra.
* :mod:`~agents.ecosystem.datasets`: Minari datasets of the classical trackers (``sph4-dataset``); the ``minari``
  extra.

A wing of its own because nothing of the project's training or evaluation imports it: each module is an adapter to
one outside tool and imports that tool only where it is used, so the rest of the package never needs those extras.
Nothing is imported here.
"""

from agents.support.identity import require_own_package

require_own_package()  # refuse to load under another distribution's 'agents' (agents.support.identity)
