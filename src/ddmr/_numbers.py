"""Numbers in the text files ddmr reads (wheel inputs, waypoints): plain decimals only.

Python's ``float`` also takes ``6_0`` (60), ``١``, ``infinity`` and surrounding spaces of
any kind; a CSV cell that is not a plain decimal or scientific number is a mistake to
report, not a number to guess.
"""

import math
import re

#: A plain decimal or scientific number: ``6``, ``-0.5``, ``.5``, ``1.2e-3``.
PLAIN_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
#: The words for a non-finite number, to say "must be finite" rather than "not a number".
NOT_FINITE = re.compile(r"[+-]?(?:inf|infinity|nan)", re.IGNORECASE)


def plain_number(text: str) -> float | None:
    """``float(text)`` if ``text`` is a plain, finite decimal number, else ``None``.

    >>> plain_number(" 1.5e3 "), plain_number("6_0"), plain_number("inf"), plain_number("0x10")
    (1500.0, None, None, None)
    """
    text = text.strip()
    if not PLAIN_NUMBER.fullmatch(text):
        return None
    value = float(text)
    return value if math.isfinite(value) else None
