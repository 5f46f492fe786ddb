"""The waypoints of a CSV text (:func:`parse_waypoint_csv`), for ``trajectory.file`` of a
``kind = "waypoints"`` scenario."""

from __future__ import annotations

import math

#: Header names of the x and y columns (compared without case, spaces and quotes).
X_NAMES = ("x", "x_m", "x[m]", "x(m)")
Y_NAMES = ("y", "y_m", "y[m]", "y(m)")


def _cell_name(cell: str) -> str:
    return cell.strip().strip("\"'").replace(" ", "").lower()


def parse_waypoint_csv(text: str) -> list[tuple[float, float]]:
    """The waypoints [m] of a CSV text, in the forms such files come in.

    Blank lines and lines that start with ``#`` are skipped. The separator is that of the
    first other line: ``;``, a tab, ``,``, or else runs of spaces. That line is a header
    when it is not all numbers: it names the x and y columns (``x,y``, ``X,Y``, ``x_m,y_m``,
    ``x [m]``..., any case, in any position; other columns are ignored); without a header the
    first two columns are x and y (further ones ignored). Each later line gives two plain
    numbers (``1``, ``-0.5``, ``2.5e-3``) in those columns.

    Raises ``ValueError`` ``line N: ... found '...'`` naming the file's line (1-based, blank
    and comment lines counted) and what it holds; a waypoint that repeats the one before it
    is named with both lines.

    >>> parse_waypoint_csv("# my path\\nX_m;Y_m;speed\\n0;0;1\\n\\n1.5;0;1\\n")
    [(0.0, 0.0), (1.5, 0.0)]
    >>> parse_waypoint_csv("0 0\\n2 1\\n")
    [(0.0, 0.0), (2.0, 1.0)]
    """
    from .._numbers import NOT_FINITE, PLAIN_NUMBER
    rows = [(n, ln.strip()) for n, ln in enumerate(text.splitlines(), 1)]
    rows = [(n, ln) for n, ln in rows if ln and not ln.startswith("#")]
    if not rows:
        return []                 # the caller says how many waypoints it needs
    first_n, first = rows[0]
    sep = next((c for c in (";", "\t", ",") if c in first), None)

    def cells(line: str) -> list[str]:
        return [c.strip() for c in (line.split(sep) if sep else line.split())]

    def number(cell: str) -> float | None:
        cell = cell.strip().strip("\"'")
        return float(cell) if PLAIN_NUMBER.fullmatch(cell) or NOT_FINITE.fullmatch(cell) else None

    head = cells(first)
    numeric = len(head) >= 2 and all(number(c) is not None for c in head[:2])
    if numeric:
        ix, iy, data = 0, 1, rows
    else:
        names = [_cell_name(c) for c in head]
        ix = next((i for i, c in enumerate(names) if c in X_NAMES), None)
        iy = next((i for i, c in enumerate(names) if c in Y_NAMES), None)
        if ix is None or iy is None:
            raise ValueError(f"line {first_n}: found {first!r}: expected a header naming the x and y columns "
                             "(x,y or X,Y or x_m,y_m; separated by ',', ';' or tabs) or two numbers x,y")
        data = rows[1:]
    shown = "the first two columns" if numeric else f"columns {head[ix]!r} and {head[iy]!r}"
    points, lines = [], []
    for n, ln in data:
        row = cells(ln)
        values = [number(row[i]) if i < len(row) else None for i in (ix, iy)]
        if values[0] is None or values[1] is None:
            raise ValueError(f"line {n}: expected two numbers x,y ({shown}"
                             f"{', separated by ' + repr(sep) if sep else ''}), found {ln!r}")
        x, y = values
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"line {n}: waypoints must be finite, found {ln!r}")
        if points and (x, y) == points[-1]:
            raise ValueError(f"line {n}: waypoint ({x:g}, {y:g}) repeats the one before it (line {lines[-1]})")
        points.append((x, y))
        lines.append(n)
    return points
