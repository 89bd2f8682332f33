"""Trackers for the sph4 straight-path task: the paper's geometric expert, CLIK and PPO (with imitation)."""
