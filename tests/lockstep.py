"""Lock-step checks shared by the test files: two trackers acting alike, a vector env's sub-envs stepping as single
envs do."""

import numpy as np


def assert_same_actions(env, tracker, reference, options: dict, steps: int) -> None:
    """``tracker`` and ``reference`` (EnvTrackers) give identical actions for ``steps`` steps of one episode of
    ``env`` reset with ``options`` (the env follows ``reference``)."""
    obs, _ = env.reset(options=options)
    tracker.reset(env)
    reference.reset(env)
    for _ in range(steps):
        action = reference.act(obs, env)
        np.testing.assert_array_equal(tracker.act(obs, env), action)
        obs, *_ = env.step(action)


def step_alike(venv, singles, steps: int, seed: int = 3) -> None:
    """Step the native vector env and its single-env twins (one per sub-env) with the same random actions."""
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        actions = rng.uniform(-1, 1, (len(singles), 4))
        venv.step(actions)
        for k, env in enumerate(singles):
            env.step(actions[k])
