"""``python scripts/plot_time_to_quality.py``: the checkout form of the ``sph4-plot-time-to-quality`` command.

It runs :func:`agents.commands.plot_time_to_quality.main` (also ``python -m agents.commands.plot_time_to_quality``),
whose module holds the parser and the documentation.
"""

import sys

from agents.commands.plot_time_to_quality import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
