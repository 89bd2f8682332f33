"""What a policy sees and how its action is composed, built once for training and evaluation alike.

* :mod:`~agents.policy.features`: the extra inputs computed from the env's observation (fine goal, joint-space and
  null-space features) and the Gymnasium wrapper that appends them.
* :mod:`~agents.policy.residual`: a residual policy on a tracker: the env takes ``clip(expert + scale · policy)``,
  and the policy sees its expert's action (and a servo-steered expert's servo error).
* :mod:`~agents.policy.input`: the two chained, with the history (:class:`~agents.policy.input.PolicyInput`), as
  training, validation and evaluation all build them from a run's config.

A wing of its own because both :mod:`agents.training` and :mod:`agents.evaluation` must build the same input from
the same config (a model evaluated on inputs it was not trained on fails quietly), so it sits below both and
belongs to neither. The SB3 ``VecEnv`` forms of the features and of the history are in :mod:`agents.training.sb3`,
beside the native env's adapter; :meth:`~agents.policy.input.PolicyInput.wrap` stacks them.

Nothing is imported here: the features need only numpy and Gymnasium, the residual and the input stable-baselines3.
"""

from agents.support.identity import require_own_package

require_own_package()  # refuse to load under another distribution's 'agents' (agents.support.identity)
