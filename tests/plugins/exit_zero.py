"""A plug-in that calls sys.exit(0) as it is imported (nothing after that line ever runs)."""

import sys

sys.exit(0)
