"""``python scripts/generate_catalogue.py``: the checkout form of the ``sph4-generate-catalogue`` command.

It runs :func:`agents.commands.generate_catalogue.main` (also ``python -m agents.commands.generate_catalogue``),
whose module holds the parser and the documentation.
"""

import sys

from agents.commands.generate_catalogue import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
