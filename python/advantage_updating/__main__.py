"""``python -m advantage_updating``: the command line (:mod:`advantage_updating.cli`)."""

import sys

from advantage_updating.cli import main

if __name__ == "__main__":
    sys.exit(main())
