"""``python scripts/evaluate.py``: the checkout form of the ``sph4-evaluate`` command.

It runs :func:`agents.commands.evaluate.main` (also ``python -m agents.commands.evaluate``), whose module holds the
parser and the documentation.
"""

import sys

from agents.commands.evaluate import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
