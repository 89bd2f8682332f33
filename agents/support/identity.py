"""Whose ``agents`` package this is. The import name ``agents`` is not unique (the OpenAI Agents SDK's is
``agents`` too, and so may be a folder of a user's own): two distributions that ship ``agents/__init__.py`` into one
environment overwrite each other's, whichever pip installed last, without a warning. This module makes that loud:

* ``agents/__init__.py`` (this distribution's) marks the package (``__distribution__ = "sph4-env"``) and warns at
  import when its folder holds entries that are not this distribution's (:func:`foreign_entries`): another
  distribution installed into the same folder, whose own ``agents/__init__.py`` this one has replaced;
* every wing of the package (``agents.trackers``, ``agents.training``, ...) calls :func:`require_own_package` first,
  which raises one ``ImportError`` naming what the ``agents`` package is when it is not this distribution's (the
  other distribution's ``__init__.py`` replaced this one's, or another folder named ``agents`` comes first on the
  path).

The remedy in both cases is a virtual environment of its own for each (``docs/getting-started.md``).
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["DISTRIBUTION", "OWN_ENTRIES", "foreign_entries", "other_distributions", "require_own_package"]

#: This distribution's name, as ``agents.__distribution__`` records it.
DISTRIBUTION = "sph4-env"
#: What this distribution puts in the ``agents`` folder: its wings, the wheel's recipes and models, the package's
#: own file, and the interpreter's cache.
OWN_ENTRIES = frozenset({"__init__.py", "__pycache__", "commands", "configs", "ecosystem", "evaluation", "models",
                         "policy", "support", "sweeps", "trackers", "training"})


def foreign_entries(folder: str | Path) -> list[str]:
    """The entries of the ``agents`` folder ``folder`` that are not this distribution's, sorted."""
    try:
        return sorted({p.name for p in Path(folder).iterdir()} - OWN_ENTRIES)
    except OSError:  # a zip import, a folder gone: nothing to compare
        return []


def other_distributions() -> list[str]:
    """The installed distributions other than this one that provide the top-level ``agents`` (read from their
    metadata: ``importlib.metadata.packages_distributions``; only called on the way to a warning or an error)."""
    from importlib.metadata import packages_distributions

    return sorted(set(packages_distributions().get("agents", [])) - {DISTRIBUTION, "sph4_env"})


def _what(others: list[str]) -> str:
    return f"the distribution(s) {', '.join(others)}" if others else "no installed distribution (a folder of its own)"


def require_own_package() -> None:
    """Nothing if the imported ``agents`` is this distribution's; else one ``ImportError`` saying what it is.

    Raises:
        ImportError: ``agents/__init__.py`` is another's (its file and the distributions that provide ``agents``).
    """
    package = sys.modules.get("agents")
    if package is not None and getattr(package, "__distribution__", None) == DISTRIBUTION:
        return
    where = getattr(package, "__file__", None) or list(getattr(package, "__path__", []))
    raise ImportError(
        f"the import package 'agents' here ({where}) is not sph4-env's: its __init__.py comes from "
        f"{_what(other_distributions())}, installed over sph4-env's or first on the path; sph4-env's agents.* cannot "
        "run under it. Install sph4-env in a virtual environment of its own (or run from another folder if a local "
        "'agents' folder shadows it)", name="agents")
