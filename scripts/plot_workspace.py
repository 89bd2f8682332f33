"""``python scripts/plot_workspace.py``: the checkout form of the ``sph4-plot-workspace`` command.

It runs :func:`agents.commands.plot_workspace.main` (also ``python -m agents.commands.plot_workspace``), whose
module holds the parser and the documentation.
"""

import sys

from agents.commands.plot_workspace import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
