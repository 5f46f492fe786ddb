"""The files of ``ddmr plant``: wheel inputs in, states out (CSV).

The inputs file is UTF-8 text (a leading byte-order mark is skipped; LF, CRLF or CR line
ends; blank lines ignored) of at most :data:`MAX_INPUT_BYTES` bytes: a header, ``t,u_R,u_L``
(volts, ``dc``) or ``t,tau_R,tau_L`` (N m, ``torque``), then at least two rows of three
plain decimal numbers (``6``, ``-0.5``, ``1.2e-3``; no quotes, no ``inf`` or ``nan``, no
``6_0`` or ``0x10`` as Python's ``float`` would take) with ``t`` [s] strictly increasing.
Each row's input is held until the next row's time; the last row's time ends the replay.
``t`` is on the file's own clock: it need not start at 0 (the robot is at rest at the first
row's time) and may be negative.

Problems are :class:`InputError`: one line naming the file, the line and the column.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._numbers import NOT_FINITE, PLAIN_NUMBER

#: Largest inputs file read [bytes]: some 3 million rows (10 min of a 1 kHz log is 15 MB); a file at
#: the limit takes about 30 s and 0.55 GB of memory to replay and write.
MAX_INPUT_BYTES = 64 * 2**20
HEADERS = {"dc": ("t", "u_R", "u_L"), "torque": ("t", "tau_R", "tau_L")}
UNITS = {"dc": "V", "torque": "N m"}


class InputError(ValueError):
    """An inputs file that cannot be used; the message is one line naming the file and line."""


def _shown(text: str, limit: int = 40) -> str:
    r = repr(text)
    return r if len(r) <= limit else r[: limit - 4] + "...'"


#: The first bytes of files that are often mistaken for CSV text, and what they are.
_NOT_TEXT = ((b"PAR1", "a Parquet file"), (b"PK\x03\x04", "a ZIP archive (an .xlsx or .npz file?)"),
             (b"\x1f\x8b", "a gzip-compressed file"), (b"\x93NUMPY", "a NumPy .npy file"),
             (b"\x89HDF\r\n\x1a\n", "an HDF5 file"), (b"SQLite format 3\x00", "an SQLite database"),
             (b"\xd0\xcf\x11\xe0", "an old Excel (.xls) file"))


def _read_text(path: Path) -> str:
    from .._files import FileReadError, read_limited
    try:
        # a regular file only, read no further than the limit (a FIFO or /dev/zero is refused unread)
        raw = read_limited(path, MAX_INPUT_BYTES, "a CSV file")
    except FileReadError as exc:
        if exc.kind == "missing":
            raise InputError(f"--inputs: no such file: {path}") from None
        if exc.kind == "too-large" and exc.size is not None:
            raise InputError(f"--inputs {path}: {exc.size:,} bytes, more than the limit of {MAX_INPUT_BYTES:,} "
                             "bytes (some 3 million rows); split the file") from None
        if exc.kind == "too-large":           # a file that grew while read
            raise InputError(f"--inputs {path}: more than the limit of {MAX_INPUT_BYTES:,} bytes; "
                             "split the file") from None
        raise InputError(f"--inputs {path}: {exc.reason}") from None
    for magic, what in _NOT_TEXT:
        if raw.startswith(magic):
            raise InputError(f"--inputs {path}: looks like {what}, not CSV text; give the inputs as "
                             "comma-separated text (a header t,u_R,u_L or t,tau_R,tau_L, then numbers)")
    try:
        return raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise InputError(f"{path}: line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                         f"{exc.start}); the file must be plain numbers, saved as UTF-8 or ASCII") from None


def _number(path: Path, n: int, name: str, cell: str) -> float:
    if PLAIN_NUMBER.fullmatch(cell):
        value = float(cell)
        if math.isfinite(value):
            return value
        raise InputError(f"{path}: line {n}, column {name}: must be finite, got {_shown(cell)} (beyond ±1.8e308)")
    if NOT_FINITE.fullmatch(cell):
        raise InputError(f"{path}: line {n}, column {name}: must be finite, got {_shown(cell)}")
    raise InputError(f"{path}: line {n}, column {name}: not a number: {_shown(cell)} "
                     "(expected a plain decimal number such as 6, -0.5 or 1.2e-3)")


def read_inputs_csv(path: Path | str, actuator: str) -> tuple[np.ndarray, np.ndarray]:
    """Read the inputs file (see the module docstring).

    Returns ``t`` (n,) [s] and the inputs (n, 2), ``(u_R, u_L)`` [V] or ``(τ_R, τ_L)`` [N m];
    raises :class:`InputError`.
    """
    path = Path(path)
    expected = HEADERS[actuator]
    lines = _read_text(path).splitlines()          # one string a line: the least memory for the text
    h = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if h is None:
        raise InputError(f"{path}: empty file; expected the header {','.join(expected)} and at least 2 rows")
    header = tuple(c.strip() for c in lines[h].split(","))
    if header != expected:
        other = next((a for a, hd in HEADERS.items() if hd == header), None)
        hint = f" (that is the header for --actuator {other})" if other else ""
        raise InputError(f"{path}: line {h + 1}: header must be {','.join(expected)} for --actuator {actuator}, "
                         f"got {_shown(lines[h].strip())}{hint}")
    rows = np.empty((len(lines) - h - 1, 3))
    k, previous, first_line = 0, "", 0
    for n in range(h + 2, len(lines) + 1):
        ln = lines[n - 1]
        if not ln.strip():
            continue
        cells = [c.strip() for c in ln.split(",")]
        if len(cells) != 3:
            raise InputError(f"{path}: line {n}: expected 3 values ({','.join(expected)}), got {len(cells)}")
        for j, (name, cell) in enumerate(zip(expected, cells)):
            rows[k, j] = _number(path, n, name, cell)
        if k and rows[k, 0] <= rows[k - 1, 0]:
            raise InputError(f"{path}: line {n}: time must increase, got t={cells[0]} after t={previous}")
        previous, first_line, k = cells[0], first_line or n, k + 1
    del lines
    rows = rows[:k]
    if k == 0:
        raise InputError(f"{path}: no data rows after the header; expected at least 2 (each input is held "
                         "until the next row's time)")
    if k == 1:
        raise InputError(f"{path}: only one data row (line {first_line}); expected at least 2: each input is "
                         "held until the next row's time, so the last row's time ends the replay")
    return rows[:, 0].copy(), rows[:, 1:].copy()


def clipped(inputs: np.ndarray, limit: float) -> tuple[int, float, int]:
    """(how many rows ask for more than ``±limit``, the largest |input|, the first such row index)."""
    over = np.abs(inputs).max(axis=1) > limit
    count = int(over.sum())
    return count, float(np.abs(inputs).max()), int(np.argmax(over)) if count else -1


def write_states_csv(path: Path, t: np.ndarray, labels, states: np.ndarray) -> None:
    """``t`` and the states, one row per input row, every number to 17 significant digits."""
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(("t", *labels)) + "\n")
        for start in range(0, len(t), 4096):
            block = np.column_stack([t[start:start + 4096], states[start:start + 4096]])
            fh.write("".join(",".join(format(v, ".17g") for v in row) + "\n" for row in block.tolist()))
