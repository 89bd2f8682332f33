"""The tiny training config the training tests share: a few hundred PPO steps on 8 envs, no imitation."""

from agents import training as train

#: Sections of the tiny config (partial: the rest are the defaults).
TINY = {
    "ppo": {"n_steps": 64, "batch_size": 256, "n_epochs": 2},
    "policy": {"net_arch": [16, 16]},
    # one torch thread: the suite runs on two pytest-xdist workers, one per core (two threads each would contend)
    "train": {"total_timesteps": 2048, "n_envs": 8, "checkpoint_freq": 1024, "progress_bar": False, "verbose": 0,
              "torch_threads": 1},
    "eval": {"freq": 1024, "n_tasks": 2, "final": False},
    "bc": {"enabled": False},  # the default warm start costs minutes; its own tests switch it on, small
    "dagger": {"enabled": False},
}


def tiny_config(**sections) -> train.Config:
    """:data:`TINY` with the given sections' keys overriding it (``tiny_config(ppo={"n_epochs": 1})``)."""
    data = {k: dict(v) for k, v in TINY.items()}
    for name, values in sections.items():
        data.setdefault(name, {}).update(values)
    return train.config_from_dict(data)
