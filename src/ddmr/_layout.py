"""Layouts generated from declarations: blocks of a flat buffer, and (nested) NamedTuples
read from and written to flat float rows.

The compiled kernels keep many values in flat arrays (a run's constants in a batch, a
group of lanes' state). Their offsets and their readers are generated here from the
sizes and the NamedTuple types, never written by hand.
"""

from __future__ import annotations

from typing import Any

from ._jit import njit, on_ready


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
    is generated for the type: straight-line loads."""
    j = [0]

    def build(t):
        items = []
        for v in t:
            if isinstance(v, tuple):
                items.append(build(v))
                continue
            x = buf[base + j[0] * stride]
            j[0] += 1
            items.append(int(x) if isinstance(v, int) else float(x))
        return type(t)(*items) if hasattr(t, "_fields") else tuple(items)
    return build(template)


def _unflatten_impl(buf, base, stride, template):
    import numba
    ns: dict[str, Any] = {}
    count = [0]

    def expr(t):
        if isinstance(t, numba.types.BaseTuple):
            items = [expr(ti) for ti in t.types]
            if isinstance(t, (numba.types.NamedTuple, numba.types.NamedUniTuple)):
                name = f"T{len(ns)}"
                ns[name] = t.instance_class
                return f"{name}({', '.join(items)})"
            return "(" + "".join(f"{i}, " for i in items) + ")"
        j = count[0]
        count[0] += 1
        e = f"buf[base + {j} * stride]"
        return f"int({e})" if isinstance(t, numba.types.Integer) else e

    exec(f"def f(buf, base, stride, template):\n    return {expr(template)}\n", ns)
    return ns["f"]


@on_ready
def _register_unflatten():
    """numba's inlined :func:`unflatten` (generated per type), once numba is imported."""
    from numba.extending import overload
    overload(unflatten, inline="always")(_unflatten_impl)


def strided_reader(template, stride: int, *, given: tuple[int, ...] = (), name: str = "read"):
    """A compiled, inlined ``read(buf, base[, head])`` of ``template``'s (nested) tuple type
    from ``buf[base + j * stride]``, as straight-line code at constant offsets: the form in
    which a loop over the lanes of :mod:`ddmr.sim.batch` vectorises (numba's typed-IR inline
    of :func:`unflatten` keeps LLVM from it). ``given``: the indices of the leaves (in
    :func:`flatten` order) that are arguments instead, ``read(buf, base, g0, g1, ...)``: an
    integer leaf (a part's kind) read as ``int(buf[...])`` keeps LLVM from vectorising the
    lanes' loop, as given it does not."""
    ns: dict[str, Any] = {}
    count = [0]

    def expr(t):
        if isinstance(t, tuple):
            items = [expr(v) for v in t]
            if hasattr(t, "_fields"):
                key = f"T{len(ns)}"
                ns[key] = type(t)
                return f"{key}({', '.join(items)})"
            return "(" + "".join(f"{i}, " for i in items) + ")"
        j = count[0]
        count[0] += 1
        if j in given:
            return f"g{given.index(j)}"
        e = f"buf[base + {j * stride}]"
        return f"int({e})" if isinstance(t, int) else e

    body = expr(template)
    args = "".join(f", g{i}" for i in range(len(given)))
    exec(f"def {name}(buf, base{args}):\n    return {body}\n", ns)
    return njit(inline="always", error_model="numpy")(ns[name])


def kind_leaves(cc) -> tuple[int, int]:
    """The leaf indices (in :func:`flatten` order) of the velocity loop's and the tracking
    law's kinds in the controller constants ``cc``: each part's first field, the loop's
    first of all, the law's right after the loop's constants."""
    return 0, len(flatten(cc.loop))
