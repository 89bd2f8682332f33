"""``python scripts/sweep.py``: the checkout form of the ``sph4-sweep`` command.

It runs :func:`agents.commands.sweep.main` (also ``python -m agents.commands.sweep``), whose module holds the parser
and the documentation.
"""

import sys

from agents.commands.sweep import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
