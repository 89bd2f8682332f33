"""``python scripts/compare_algorithms.py``: the checkout form of the ``sph4-compare-algorithms`` command.

It runs :func:`agents.commands.compare_algorithms.main` (also ``python -m agents.commands.compare_algorithms``),
whose module holds the parser and the documentation.
"""

import sys

from agents.commands.compare_algorithms import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
