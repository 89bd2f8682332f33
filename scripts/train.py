"""``python scripts/train.py``: the checkout form of the ``sph4-train`` command.

It runs :func:`agents.commands.train.main` (also ``python -m agents.commands.train``), whose module holds the parser
and the documentation.
"""

import sys

from agents.commands.train import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
