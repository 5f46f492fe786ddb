"""A plug-in that raises as it is imported (nothing after that line ever runs)."""

raise RuntimeError("no licence server")
