"""``python scripts/dataset.py``: the checkout form of the ``sph4-dataset`` command.

It runs :func:`agents.commands.dataset.main` (also ``python -m agents.commands.dataset``), whose module holds the
parser and the documentation.
"""

import sys

from agents.commands.dataset import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
