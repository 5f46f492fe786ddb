"""Layouts generated from declarations: blocks of a flat buffer, and (nested) NamedTuples
read from and written to flat float rows.

The compiled kernels keep many values in flat arrays (a run's constants in a batch, a
group of lanes' state). Their offsets and their readers are generated here from the
sizes and the NamedTuple types, never written by hand.
"""

from __future__ import annotations

from typing import Any

import numba
from numba.extending import overload


def layout(**sizes: int) -> dict[str, int]:
    """Offsets of consecutive blocks of the given sizes, in order, and ``"_total"``.

    >>> layout(state=3, command=2)
    {'state': 0, 'command': 3, '_total': 5}
    """
    out, at = {}, 0
    for name, size in sizes.items():
        out[name] = at
        at += int(size)
    out["_total"] = at
    return out


def flatten(nt) -> list[float]:
    """The numbers of a (nested) tuple or NamedTuple, depth first, in field order.

    >>> from typing import NamedTuple
    >>> class P(NamedTuple):
    ...     a: float
    ...     b: tuple
    >>> flatten(P(1.0, (2.0, 3)))
    [1.0, 2.0, 3.0]
    """
    out: list[float] = []
    for value in nt:
        if isinstance(value, tuple):
            out += flatten(value)
        else:
            out.append(float(value))
    return out


def unflatten(buf, base, stride, template):
    """A value of ``template``'s (nested) tuple type from ``buf[base + j * stride]``, the
    inverse of :func:`flatten` (integer leaves are read back as ints). Compiled, the reader
    is generated for the type: straight-line loads at constant offsets."""
    return _unflatten_head(buf, base, stride, template, None)


def unflatten_head(buf, base, stride, template, head):
    """:func:`unflatten` with the first leaf given as ``head`` instead of read (e.g. a
    kind that is the same for every lane, passed to the kernel as a scalar)."""
    return _unflatten_head(buf, base, stride, template, head)


def _unflatten_head(buf, base, stride, template, head):
    j = [0]

    def build(t):
        items = []
        for v in t:
            if isinstance(v, tuple):
                items.append(build(v))
                continue
            x = head if (j[0] == 0 and head is not None) else buf[base + j[0] * stride]
            j[0] += 1
            items.append(int(x) if isinstance(v, int) else float(x))
        return type(t)(*items) if hasattr(t, "_fields") else tuple(items)
    return build(template)


def _reader(template, with_head: bool):
    ns: dict[str, Any] = {}
    count = [0]

    def expr(t):
        if isinstance(t, (numba.types.BaseTuple,)):
            items = [expr(ti) for ti in t.types]
            if isinstance(t, (numba.types.NamedTuple, numba.types.NamedUniTuple)):
                name = f"T{len(ns)}"
                ns[name] = t.instance_class
                return f"{name}({', '.join(items)})"
            return "(" + "".join(f"{i}, " for i in items) + ")"
        j = count[0]
        count[0] += 1
        e = "head" if (j == 0 and with_head) else f"buf[base + {j} * stride]"
        return f"int({e})" if isinstance(t, numba.types.Integer) else e

    body = expr(template)
    args = "buf, base, stride, template" + (", head" if with_head else "")
    exec(f"def f({args}):\n    return {body}\n", ns)
    return ns["f"]


@overload(unflatten, inline="always")
def _unflatten_impl(buf, base, stride, template):
    return _reader(template, False)


@overload(unflatten_head, inline="always")
def _unflatten_head_impl(buf, base, stride, template, head):
    return _reader(template, True)
