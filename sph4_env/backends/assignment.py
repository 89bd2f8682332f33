"""The one check of ``BatchBackend.assign``'s arguments, shared by every batch backend."""

from __future__ import annotations

import numpy as np

__all__ = ["checked_assignment"]


def checked_assignment(idx, plants, count: int) -> tuple[np.ndarray, np.ndarray]:
    """``(idx, plants)`` as index arrays, or a ``ValueError`` naming what is wrong: ``plants`` not one per sub-env of
    ``idx``, or a plant index outside ``[0, count)`` (``count``: the batch's plants, P)."""
    idx, plants = np.asarray(idx, dtype=np.intp).reshape(-1), np.asarray(plants, dtype=np.intp).reshape(-1)
    if idx.shape != plants.shape:
        raise ValueError(f"assign needs one plant per sub-env: {len(idx)} sub-envs, {len(plants)} plants")
    if plants.size and (plants.min() < 0 or plants.max() >= count):
        raise ValueError(f"plant indices must be in [0, {count}), got {plants.tolist()}")
    return idx, plants
