"""``python scripts/train_adaptation.py``: the checkout form of the ``sph4-train-adaptation`` command.

It runs :func:`agents.commands.train_adaptation.main` (also ``python -m agents.commands.train_adaptation``), whose
module holds the parser and the documentation.
"""

import sys

from agents.commands.train_adaptation import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
