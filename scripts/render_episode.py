"""``python scripts/render_episode.py``: the checkout form of the ``sph4-render-episode`` command.

It runs :func:`agents.commands.render_episode.main` (also ``python -m agents.commands.render_episode``), whose
module holds the parser and the documentation.
"""

import sys

from agents.commands.render_episode import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
