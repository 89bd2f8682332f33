"""What a tracker may know of the gravity sag: the design's, and the shape a plant's takes.

A servo's static sag is its gravity load over its gain. A plant of this arm that departs from its design in the
parts' mass (``m`` times), a payload at the tip (``p`` kg) and the servos' lag (``s`` times slower: gains ``s²``
lower) therefore sags by

    plant sag(q) = a · design sag(q) + b · sag of 1 kg at the tip(q),        a = m s²,  b = p s²

exactly (damping and dry friction change how the arm moves, not where it rests). :class:`SagModels` holds the two
shapes for an env's parameters, fitted once (``GravitySag`` of the design, and of the design with a payload); the
adaptive trackers estimate the plant's sag in that frame (:mod:`agents.trackers.adaptive` as its prior,
:mod:`agents.trackers.learned` as the two numbers its module infers). Units: joints [rad, mm, rad, mm], rows (N, 4).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["UNIT_PAYLOAD", "SagModels", "sag_latent"]

#: The payload (kg) whose sag, over the design's, gives the sag of one kilogram at the tip (the sag is linear in it).
UNIT_PAYLOAD = 0.1


def sag_latent(plant: Mapping) -> tuple[float, float]:
    """``(a, b)`` of a plant's fields (``mujoco_options`` keys; a field not given is the design's)."""
    s2 = float(plant.get("plant_lag_scale", 1.0)) ** 2
    return s2 * float(plant.get("plant_mass_scale", 1.0)), s2 * float(plant.get("payload_mass", 0.0))


class SagModels:
    """The design's sag and the sag of one kilogram at the tip for envs of ``params`` (MuJoCo).

    Args:
        params: The env's :class:`~sph4_env.params.EnvParams`; its ``mujoco_options`` less their plant fields are the
            design (what a controller knows).

    Attributes:
        design: The design's ``GravitySag`` (callable on joints (4, ...)).
        design_coef, per_kg_coef: (4, 5) coefficients of the two shapes on ``GravitySag.basis``.
        servo_lag: The lag the servos were tuned for, s.
    """

    def __init__(self, params):
        from sph4_env.backends import make_backend
        from sph4_env.plants import PLANT_FIELDS

        options = {k: v for k, v in (params.mujoco_options or {}).items() if k not in PLANT_FIELDS}
        design_params = params.replace(plant_distribution=None, mujoco_options=options)
        design = make_backend(design_params)
        loaded = make_backend(design_params, {"payload_mass": UNIT_PAYLOAD})
        self.design = design.gravity_sag
        self.design_coef = design.gravity_sag.coef
        self.per_kg_coef = (loaded.plant_sag.coef - self.design_coef) / UNIT_PAYLOAD
        self.servo_lag = design.params.servo_lag

    def design_sag(self, q: np.ndarray) -> np.ndarray:
        """The design's sag (N, 4) at joints ``q`` (N, 4)."""
        return self.design(np.asarray(q, dtype=np.float64).T).T

    def per_kg_sag(self, q: np.ndarray) -> np.ndarray:
        """The sag (N, 4) one kilogram at the tip adds at joints ``q`` (N, 4), on the design's servos."""
        basis = self.design.basis(np.asarray(q, dtype=np.float64).T)  # (5, N)
        return (self.per_kg_coef @ basis).T

    def plant_sag(self, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The sag (N, 4) of the plants ``(a, b)`` (N,) each at joints ``q`` (N, 4)."""
        return np.asarray(a)[:, None] * self.design_sag(q) + np.asarray(b)[:, None] * self.per_kg_sag(q)
