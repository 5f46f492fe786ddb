"""``ddmr reproduce``: the paper's whole study."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from .common import parse_formats


def cmd_reproduce(args) -> int:
    from ..analysis.outputs import said
    from ..analysis.reproduce import reproduce, reproduction_warnings
    formats = parse_formats(args.format)
    start = time.perf_counter()
    _, table, target = reproduce(Path(args.out), gains=args.gains, formats=formats, force=args.force)
    print(table)
    print(f"\n{said(target)}/ (report.html, metrics.json, metrics.csv, reproduction.md, figures/, runs/) "
          f"in {time.perf_counter() - start:.1f} s")
    for warning in reproduction_warnings(target.path):
        print(f"ddmr: warning: {warning}", file=sys.stderr)
    return 0

