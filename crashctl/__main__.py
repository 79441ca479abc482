"""``python -m crashctl``: the ``crashctl`` command (see `crashctl.cli`)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
