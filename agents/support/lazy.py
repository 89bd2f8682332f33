"""Names of a package loaded on first use (PEP 562), so that importing one light submodule does not load the rest.

``agents.training`` and ``agents.evaluation`` offer their main names at the package (``from agents.training import
train``) but must not import torch, stable-baselines3 or yaml when only their config or their defaults are read (a
command's ``--help`` on a core install). Each calls :func:`lazy_names` with where its names are defined.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable, Mapping, MutableMapping, Sequence

__all__ = ["lazy_names"]


def lazy_names(namespace: MutableMapping, sources: Mapping[str, str],
               names: Sequence[str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The package's ``__getattr__`` and ``__dir__``.

    Args:
        namespace: the package's ``globals()`` (a name once loaded is set there, a plain attribute from then on).
        sources: each name's module (absolute, ``"agents.training.run"``).
        names: the package's ``__all__``.
    Returns:
        ``(__getattr__, __dir__)``: a name of ``sources`` is imported from its module; any other name that is a
        submodule is that submodule (``agents.training.envs`` after ``import agents.training``, as when the package
        imported its modules); else ``AttributeError``.
    """
    package = namespace["__name__"]

    def __getattr__(name: str):
        if name in sources:
            value = getattr(importlib.import_module(sources[name]), name)
        elif not name.startswith("__") and importlib.util.find_spec(f"{package}.{name}") is not None:
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *names})

    return __getattr__, __dir__
