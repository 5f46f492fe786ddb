"""The corpus of users' velocity loops (tests/test_plugins.py): files for ddmr to import, some
of which exit or raise as they are imported. pytest never collects them (--doctest-modules
would import every one)."""

collect_ignore_glob = ["*.py"]
