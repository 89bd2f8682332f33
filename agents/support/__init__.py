"""What every wing uses and none owns: the user's mistakes, the commands' guard, progress, and the shipped files.

* :mod:`~agents.support.errors`: the exceptions that mean "the user asked for something that cannot be done" (a
  config key, a task file, a run folder, a report in the way; Ctrl-C with what was kept).
* :mod:`~agents.support.cli`: how the command lines (:mod:`agents.commands`) report them: one line and exit
  status 2 (130 after Ctrl-C), a missing extra named.
* :mod:`~agents.support.progress`: count, rate and ETA of the long phases (imitation, PPO, evaluations, datasets).
* :mod:`~agents.support.shipped`: the recipes (``configs/``) and the trained models (``models/``) by name, from a
  checkout or an installed wheel.
* :mod:`~agents.support.lazy`: a package's names loaded on first use (``agents.training``, ``agents.evaluation``).

A package of their own, not the top of :mod:`agents`, so that ``agents/`` holds only wings; they are not one wing's
either: the trackers, the training, the evaluation, the sweeps and the ecosystem's adapters all raise the errors
and show progress, and read the shipped files. They import nothing of the project but ``sph4_env`` (the commands'
argument parser, the file errors), so any module may import them; nothing is imported here.
"""

from .identity import require_own_package

require_own_package()  # refuse to load under another distribution's 'agents' (agents.support.identity)
