"""The controller protocol: what a velocity loop is, and the registry the rest is generated from.

A velocity loop makes the body velocities ``(v, ω)`` follow the kinematic law's commands
``(v_c, ω_c)``. It is one class, in one file:

* a frozen, keyword-only dataclass of its parameters, each declared with :func:`param`
  (unit, bounds, symbol, description): the scenario section ``[controller.NAME]``, the
  docs, the report's parameter table, the sweep's choices and ``ddmr schema`` are generated
  from these declarations;
* ``name`` (the scenario's ``velocity_loop = "NAME"``), ``title`` and ``state``: the names
  of its state slots (at most :data:`N_LOOP_STATE`);
* ``Consts``: the NamedTuple of floats the compiled law reads (by default one field per
  numeric parameter; :meth:`VelocityLoop.kernel_values` may derive others);
* ``law`` and ``init``: compiled functions (``ddmr._jit.jit_inline``) on scalars::

      law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max) -> (u_R, u_L, rates, sigma_1, sigma_2)
      init(k, e_v, e_w) -> slots

  ``k`` its ``Consts``; ``s`` the measured state (``x, y, θ, v, ω, i_R, i_L, odo``);
  ``e_v = v_c − v`` and ``e_w = ω_c − ω``; ``vc_dot, wc_dot`` the exact time derivatives of
  the commands; ``xc`` its state slots; ``pn`` the nominal plant's
  :class:`ddmr.model.plant.PlantConsts` (what the controller believes); ``u_max`` the
  input limit. It returns the raw wheel commands (V with DC motors, N m with ideal
  torque), the rates of its slots (a tuple of ``len(state)``), and two diagnostics
  (sliding surfaces; NaN if it has none);
* optionally :meth:`VelocityLoop.sample_period_limit_s` (the shortest filter time constant
  a sampled loop must not exceed) and :meth:`VelocityLoop.check_plant`.

The engines are specialised on the type of the constants (generated dispatch, inlined:
ddmr's own loops share one compiled kernel, cached, that branches on which one runs; a
loop from a user's file gets its own copies of the kernels, cached apart under a hash of
its file, so an edit to it is always seen: :mod:`ddmr.sim.kernels`). ``docs/extending.md`` shows a
complete example.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, NamedTuple

import numba
from numba.extending import overload

from .._params import check_params, declarations, param  # noqa: F401 (the protocol's names)

#: Most state slots a velocity loop may have.
N_LOOP_STATE = 6

REGISTRY: dict[str, type["VelocityLoop"]] = {}
_BY_CONSTS: dict[type, type["VelocityLoop"]] = {}


class VelocityLoop:
    """Base of every velocity loop (see the module docstring for the protocol)."""

    name: ClassVar[str]
    title: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    state: ClassVar[tuple[str, ...]] = ()
    Consts: ClassVar[type]
    law: ClassVar[Any]
    init: ClassVar[Any]
    builtin: ClassVar[bool] = False

    def __post_init__(self) -> None:
        check_params(self)

    def kernel_values(self, nominal) -> dict[str, float]:
        """The fields of ``Consts`` for the nominal plant ``nominal`` (default: every numeric
        parameter as it is, booleans as 0/1)."""
        return {name: float(getattr(self, name)) for name in self.Consts._fields}

    def kernel_consts(self, nominal):
        """This loop's ``Consts`` for the compiled law."""
        self.check_plant(nominal)
        values = self.kernel_values(nominal)
        return self.Consts(**{k: float(values[k]) for k in self.Consts._fields})

    def check_plant(self, nominal) -> None:
        """``ValueError`` if this loop cannot drive ``nominal`` (e.g. it needs DC motors)."""

    def sample_period_limit_s(self, *, named: bool = False):
        """Smallest time constant [s] of the filters in use (a sampled loop's period must not
        exceed it); ``math.inf`` if none. With ``named``: ``(τ, field)``."""
        return (math.inf, "") if named else math.inf

    @classmethod
    def retune_hints(cls) -> tuple[str, str]:
        """``(gains, calmer)``: the scenario keys to retune, and how to calm the inputs (for
        the warnings of a run)."""
        keys = [n for n, d in declarations(cls).items() if d["section"] and d["choices"] is None]
        gains = f"controller.{cls.name}." + ", ".join(keys) if keys else f"[controller.{cls.name}]"
        return gains, f"lower the gains ({gains})"


def _numeric(t) -> bool:
    return t in (float, int, bool)


def register(cls: type[VelocityLoop]) -> type[VelocityLoop]:
    """Add ``cls`` to :data:`REGISTRY` under ``cls.name`` (a class decorator); generates
    ``Consts`` from its numeric parameters when the class declares none. Checks the
    protocol and says what is missing."""
    where = f"velocity loop {cls.__qualname__}"
    if not (isinstance(cls, type) and issubclass(cls, VelocityLoop)):
        raise TypeError(f"{where}: must subclass ddmr.control.VelocityLoop")
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{where}: must be a dataclass (@dataclasses.dataclass(frozen=True, kw_only=True))")
    name = getattr(cls, "name", None)
    if not (isinstance(name, str) and name.isidentifier() and name.islower()):
        raise TypeError(f"{where}: `name` must be a lower-case identifier, got {name!r}")
    if name in ("kinematic", "velocity_loop") or (name in REGISTRY and REGISTRY[name] is not cls
                                                    and REGISTRY[name].builtin):
        raise ValueError(f"{where}: the name {name!r} is taken")
    state = tuple(cls.state)
    if len(state) > N_LOOP_STATE or not all(isinstance(s, str) for s in state):
        raise TypeError(f"{where}: `state` must be at most {N_LOOP_STATE} names, got {cls.state!r}")
    for fn in ("law", "init"):
        if not callable(cls.__dict__.get(fn, getattr(cls, fn, None))):
            raise TypeError(f"{where}: needs a compiled `{fn}` (see ddmr.control.protocol)")
    if "Consts" not in cls.__dict__:
        fields = [n for n, d in declarations(cls).items() if _numeric(d["type"])]
        if not fields:
            raise TypeError(f"{where}: needs numeric parameters or a `Consts` NamedTuple")
        consts = NamedTuple(f"{cls.__name__}Consts", [(f, float) for f in fields])
        consts.__module__ = cls.__module__
        cls.Consts = consts
    REGISTRY[name] = cls
    _BY_CONSTS[cls.Consts] = cls
    if cls.__dict__.get("builtin", False) and cls not in _BUILTIN:
        if _UNION:
            raise RuntimeError(f"{where}: ddmr's own loops must all be registered before the first is used")
        _BUILTIN.append(cls)
    return cls


def get_loop(name: str) -> type[VelocityLoop]:
    """The registered loop called ``name``; ``ValueError`` naming the choices otherwise."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown velocity loop {name!r}; expected one of {tuple(REGISTRY)} "
                         "or FILE.py:CLASS") from None


def loop_title(spec: str) -> str:
    """The short name of ``velocity_loop = spec`` for labels: a registered loop's ``title``
    (``"PID"``, ``"CT"``), a user's ``FILE.py:CLASS`` its class name."""
    if ":" in spec:
        return spec.rpartition(":")[2]
    cls = REGISTRY.get(spec)
    return (cls.title if cls is not None and cls.title else spec.upper())


class BuiltinLoops(NamedTuple):
    """The ``Consts`` of whichever of ddmr's own loops runs, in one type: the loop's index in
    registration order and every builtin loop's constants side by side (its own filled, the
    others 0). The loops that ship with ddmr share one compiled kernel, which branches on
    ``kind`` (passed to the batch kernels as a scalar, so that the branch is the same in
    every lane): one compilation, cached, instead of one per loop."""

    kind: int
    values: tuple


class OneLoop(NamedTuple):
    """The ``Consts`` of a user's loop as the kernels get them (``kind`` always 0): the
    kernels are specialised on the type of ``consts``."""

    kind: int
    consts: tuple


_BUILTIN: list[type] = []
_UNION: dict[str, Any] = {}


def _union_layout() -> dict[type, tuple[int, int]]:
    if "offsets" not in _UNION:
        offsets, at = {}, 0
        for cls in _BUILTIN:
            offsets[cls] = (at, len(cls.Consts._fields))
            at += len(cls.Consts._fields)
        _UNION["offsets"], _UNION["size"] = offsets, at
    return _UNION["offsets"]


def kernel_loop_consts(loop: VelocityLoop, nominal):
    """What the kernels get for ``loop``: its ``Consts`` (a user's loop) or, for ddmr's own,
    the :class:`BuiltinLoops` holding them."""
    k = loop.kernel_consts(nominal)
    cls = type(loop)
    if cls not in _BUILTIN:
        return OneLoop(0, k)
    offsets = _union_layout()
    values = [0.0] * _UNION["size"]
    at, n = offsets[cls]
    values[at:at + n] = [float(v) for v in k]
    return BuiltinLoops(_BUILTIN.index(cls), tuple(values))


def loop_of(consts) -> type[VelocityLoop]:
    """The loop class whose kernel constants ``consts`` are."""
    if isinstance(consts, BuiltinLoops):
        return _BUILTIN[consts.kind]
    return _BY_CONSTS[type(consts.consts)]


def _own(consts):
    """A loop's own ``Consts`` out of what the kernels get."""
    if isinstance(consts, BuiltinLoops):
        cls = _BUILTIN[consts.kind]
        at, n = _union_layout()[cls]
        return cls.Consts(*consts.values[at:at + n])
    return consts.consts


# --- dispatch: the compiled kernels are specialised on the type of the loop's Consts -------

def loop_law(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    """``(u_R, u_L, rates, sigma_1, sigma_2)`` of the loop whose kernel constants are ``k``,
    the rates padded to :data:`N_LOOP_STATE` (compiled: generated per type)."""
    own = _own(k)
    u_r, u_l, rates, s1, s2 = _BY_CONSTS[type(own)].law(own, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max)
    return u_r, u_l, tuple(rates) + (0.0,) * (N_LOOP_STATE - len(rates)), s1, s2


def loop_init(k, e_v, e_w):
    """The initial slots of the loop whose kernel constants are ``k``, padded to :data:`N_LOOP_STATE`."""
    own = _own(k)
    slots = _BY_CONSTS[type(own)].init(own, e_v, e_w)
    return tuple(slots) + (0.0,) * (N_LOOP_STATE - len(slots))


def _padded(items: list[str]) -> str:
    return "(" + ", ".join(items + ["0.0"] * (N_LOOP_STATE - len(items))) + ",)"


def _dispatch(k, fn: str, args: str, result):
    """The compiled dispatch of ``fn`` (``"law"`` or ``"init"``) on the type of ``k``,
    generated: one call for a user's loop, a branch on ``k.kind`` over ddmr's own.
    ``result(n)`` is the expression returned from ``r``, the loop's result, for a loop
    of ``n`` state slots."""
    cls = getattr(k, "instance_class", None)
    if cls is BuiltinLoops:
        loops = list(_BUILTIN)
    elif cls is OneLoop and getattr(k.types[1], "instance_class", None) in _BY_CONSTS:
        loops = [_BY_CONSTS[k.types[1].instance_class]]
    else:
        raise numba.core.errors.TypingError(f"not the Consts of a registered velocity loop: {k}")
    ns: dict[str, Any] = {}
    lines = [f"def f(k, {args}):"]
    for j, loop in enumerate(loops):
        ns[f"F{j}"], ns[f"C{j}"] = getattr(loop, fn), loop.Consts
        if cls is BuiltinLoops:
            at, n = _union_layout()[loop]
            own = f"C{j}(" + ", ".join(f"k.values[{at + m}]" for m in range(n)) + ")"
            lines.append("    else:" if j == len(loops) - 1 else f"    {'if' if j == 0 else 'elif'} k.kind == {j}:")
            pad = "        "
        else:
            own, pad = "k.consts", "    "
        lines.append(f"{pad}r = F{j}({own}, {args})")
        lines.append(f"{pad}return {result(len(loop.state))}")
    exec("\n".join(lines) + "\n", ns)
    return ns["f"]


@overload(loop_law, inline="always")
def _loop_law_impl(k, s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max):
    return _dispatch(k, "law", "s, e_v, e_w, vc_dot, wc_dot, xc, pn, u_max",
                     lambda n: f"r[0], r[1], {_padded([f'r[2][{j}]' for j in range(n)])}, r[3], r[4]")


@overload(loop_init, inline="always")
def _loop_init_impl(k, e_v, e_w):
    return _dispatch(k, "init", "e_v, e_w", lambda n: _padded([f"r[{j}]" for j in range(n)]))
