"""``python -m ddmr.cli``: the ``ddmr`` command (as ``python -m ddmr``)."""

import sys

from . import main

if __name__ == "__main__":
    sys.exit(main())
