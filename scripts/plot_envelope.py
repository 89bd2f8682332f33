"""``python scripts/plot_envelope.py``: the checkout form of the ``sph4-plot-envelope`` command.

It runs :func:`agents.commands.plot_envelope.main` (also ``python -m agents.commands.plot_envelope``), whose module
holds the parser and the documentation.
"""

import sys

from agents.commands.plot_envelope import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
