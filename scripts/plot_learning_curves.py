"""``python scripts/plot_learning_curves.py``: the checkout form of the ``sph4-plot-learning-curves`` command.

It runs :func:`agents.commands.plot_learning_curves.main` (also ``python -m agents.commands.plot_learning_curves``),
whose module holds the parser and the documentation.
"""

import sys

from agents.commands.plot_learning_curves import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
