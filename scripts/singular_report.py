"""``python scripts/singular_report.py``: the checkout form of the ``sph4-singular-report`` command.

It runs :func:`agents.commands.singular_report.main` (also ``python -m agents.commands.singular_report``), whose
module holds the parser and the documentation.
"""

import sys

from agents.commands.singular_report import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
