"""The controller protocol: what a velocity loop and a tracking law are, and the registries
the rest is generated from.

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

The engines are specialised on the type of the constants (generated dispatch: ddmr's own
loops share one compiled kernel, cached, that branches on which one runs and calls each
loop compiled on its own, inlined only into the batch engine's SIMD lanes; a
loop from a user's file gets its own copies of the kernels, cached apart under a hash of
its file, so an edit to it is always seen: :mod:`ddmr.sim.kernels`). ``docs/extending.md`` shows a
complete example.

A tracking law turns the pose error into the velocity commands ``(v_c, ω_c)`` (KBBC,
Ramsete, LTV-LQR, ...). It is one class too: the same parameter dataclass, ``name``,
``title``, ``summary``, ``Consts``, and a compiled ``law``::

      law(c, s, ref) -> (e_x, e_y, e_θ, v_c, ω_c, v̇_c, ω̇_c, V)

``c`` its ``Consts``; ``s`` the measured state; ``ref`` the reference
``(x_r, y_r, θ_r, v_r, ω_r, v̇_r, ω̇_r)``. It returns the robot-frame errors it saw, the
commands and their exact time derivatives (for the velocity loop's feed-forward; they
use the measured ``v, ω``), and a Lyapunov function or cost-to-go (NaN if it has none).
Its section is ``[controller.NAME]`` (KBBC's is ``[controller.kinematic]``, as always).
Every tracking law composes with every velocity loop; each family has its own
registry (:data:`REGISTRY`, :data:`TRACKING_REGISTRY`), one namespace of names.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, NamedTuple

from .._params import check_params, declarations, param  # noqa: F401 (the protocol's names)

#: Most state slots a velocity loop may have.
N_LOOP_STATE = 6

class _Part:
    """What velocity loops and tracking laws have in common."""

    name: ClassVar[str]
    title: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    Consts: ClassVar[type]
    law: ClassVar[Any]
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


class VelocityLoop(_Part):
    """Base of every velocity loop (see the module docstring for the protocol)."""

    state: ClassVar[tuple[str, ...]] = ()
    init: ClassVar[Any]


class TrackingLaw(_Part):
    """Base of every tracking law (see the module docstring for the protocol)."""

    #: its scenario section, ``[controller.SECTION]`` (default: its name)
    section: ClassVar[str] = ""
    #: True for a law that runs only in the single-run engine (one with a :meth:`planner`)
    single_run_only: ClassVar[bool] = False

    @classmethod
    def section_key(cls) -> str:
        return cls.section or cls.name

    def timing_problem(self, period_s: float) -> str | None:
        """What is wrong with this law at the control period ``period_s`` [s], as ``"FIELD:
        message"`` (``None``: nothing)."""
        return None

    def planner(self, nominal, trajectory, period_s: float, n_steps: int):
        """``None``, or for a law that plans in Python at its own rate (NMPC) the planner of one
        run of ``n_steps`` control periods of ``period_s`` [s] on ``trajectory``, which the
        single-run engine calls between its compiled segments (``every``: samples between two
        calls; ``columns``: the names of the extra columns of the reference it writes, after
        the seven of :data:`ddmr.trajectory.base.REF_LABELS`; ``fill(k, pose, velocity, ref,
        ref_step, period_s)``: plan from the measured pose and write the plan into them;
        ``stats()``: a dict for the run's metadata). Such a law runs only in the single-run
        engine (:attr:`single_run_only`)."""
        return None


def _numeric(t) -> bool:
    return t in (float, int, bool)


class BuiltinLoops(NamedTuple):
    """The ``Consts`` of whichever of ddmr's own loops runs, in one type: the loop's index in
    registration order and every builtin loop's constants side by side (its own filled, the
    others 0). The loops that ship with ddmr share one compiled kernel, which branches on
    ``kind``: one compilation, cached, instead of one per loop. Each loop's functions are
    compiled once on their own and called from the branch, for every tracking law (not
    inlined into each law's kernel)."""

    kind: int
    values: tuple


class InlineLoops(NamedTuple):
    """:class:`BuiltinLoops` as the batch engine's lanes read them: the same numbers, with
    every loop's functions inlined into the branch (a call per lane would keep the loop
    over the lanes from vectorising; ``kind`` is passed to them as a scalar, so that the
    branch is the same in every lane)."""

    kind: int
    values: tuple


class OneLoop(NamedTuple):
    """The ``Consts`` of a user's loop as the kernels get them (``kind`` always 0): the
    kernels are specialised on the type of ``consts``."""

    kind: int
    consts: tuple


class BuiltinLaws(NamedTuple):
    """:class:`BuiltinLoops` for ddmr's own tracking laws."""

    kind: int
    values: tuple


class OneLaw(NamedTuple):
    """:class:`OneLoop` for a user's tracking law."""

    kind: int
    consts: tuple


#: names a part may not take: the other keys of ``[controller]``
_RESERVED = ("velocity_loop", "tracking", "kinematic")


class Family:
    """One kind of compiled part (velocity loops, tracking laws): its registry, the union
    of ddmr's own members that their shared kernel branches on, and the generated dispatch
    on the type of the kernel constants."""

    def __init__(self, what: str, base: type, functions: tuple[str, ...], builtin_type, one_type, *,
                 union: bool = True, inline_type=None):
        self.what, self.base, self.functions = what, base, functions
        self.Builtin, self.One, self.Inline = builtin_type, one_type, inline_type
        self._units: dict = {}
        self.union = union
        self.registry: dict[str, type] = {}
        self.by_consts: dict[type, type] = {}
        self.builtin: list[type] = []
        self._union: dict[str, Any] = {}

    def register(self, cls):
        """Add ``cls`` under ``cls.name`` (a class decorator); generates ``Consts`` from its
        numeric parameters when the class declares none. Checks the protocol and says what
        is missing."""
        where = f"{self.what} {cls.__qualname__}"
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise TypeError(f"{where}: must subclass ddmr.control.{self.base.__name__}")
        if not dataclasses.is_dataclass(cls):
            raise TypeError(f"{where}: must be a dataclass (@dataclasses.dataclass(frozen=True, kw_only=True))")
        name = getattr(cls, "name", None)
        if not (isinstance(name, str) and name.isidentifier() and name.islower()):
            raise TypeError(f"{where}: `name` must be a lower-case identifier, got {name!r}")
        taken = [f for f in FAMILIES if f is not self and name in f.registry]
        if name in _RESERVED or taken or (name in self.registry and self.registry[name] is not cls
                                          and self.registry[name].builtin):
            raise ValueError(f"{where}: the name {name!r} is taken")
        if issubclass(cls, VelocityLoop):
            state = tuple(cls.state)
            if len(state) > N_LOOP_STATE or not all(isinstance(s, str) for s in state):
                raise TypeError(f"{where}: `state` must be at most {N_LOOP_STATE} names, got {cls.state!r}")
        for fn in self.functions:
            if not callable(cls.__dict__.get(fn, getattr(cls, fn, None))):
                raise TypeError(f"{where}: needs a compiled `{fn}` (see ddmr.control.protocol)")
        if "Consts" not in cls.__dict__:
            fields = [n for n, d in declarations(cls).items() if _numeric(d["type"])]
            if not fields:
                raise TypeError(f"{where}: needs numeric parameters or a `Consts` NamedTuple")
            consts = NamedTuple(f"{cls.__name__}Consts", [(f, float) for f in fields])
            # importable as CLASS.Consts: numba's cache pickles the kernels' argument types,
            # and a class it cannot find by name is pickled by value, a new class at each
            # load that never matches (every process then compiled afresh)
            consts.__module__, consts.__qualname__ = cls.__module__, f"{cls.__qualname__}.Consts"
            cls.Consts = consts
        self.registry[name] = cls
        self.by_consts[cls.Consts] = cls
        if cls.__dict__.get("builtin", False) and cls not in self.builtin:
            if self._union:
                raise RuntimeError(f"{where}: ddmr's own {self.what}s must all be registered before the first is used")
            self.builtin.append(cls)
        return cls

    def get(self, name: str):
        """The registered part called ``name``; ``ValueError`` naming the choices otherwise."""
        try:
            return self.registry[name]
        except KeyError:
            raise ValueError(f"unknown {self.what} {name!r}; expected one of {tuple(self.registry)} "
                             "or FILE.py:CLASS") from None

    def _layout(self) -> dict[type, tuple[int, int]]:
        if "offsets" not in self._union:
            offsets, at = {}, 0
            for cls in self.builtin:
                offsets[cls] = (at, len(cls.Consts._fields))
                at += len(cls.Consts._fields)
            self._union["offsets"], self._union["size"] = offsets, at
        return self._union["offsets"]

    def kernel_consts(self, part, nominal):
        """What the kernels get for ``part``: its ``Consts`` (a user's) in :attr:`One`, or,
        for ddmr's own, the :attr:`Builtin` union holding them."""
        k = part.kernel_consts(nominal)
        cls = type(part)
        if cls not in self.builtin or not self.union:
            return self.One(0, k)
        offsets = self._layout()
        values = [0.0] * self._union["size"]
        at, n = offsets[cls]
        values[at:at + n] = [float(v) for v in k]
        return self.Builtin(self.builtin.index(cls), tuple(values))

    def inlined(self, consts):
        """``consts`` as the lanes read them: :attr:`Inline` for the union of ddmr's own."""
        if self.Inline is not None and isinstance(consts, self.Builtin):
            return self.Inline(*consts)
        return consts

    def _union_of(self, consts) -> bool:
        return isinstance(consts, self.Builtin) or (self.Inline is not None and isinstance(consts, self.Inline))

    def of(self, consts):
        """The class whose kernel constants ``consts`` are."""
        if self._union_of(consts):
            return self.builtin[consts.kind]
        return self.by_consts[type(consts.consts)]

    def own(self, consts):
        """A part's own ``Consts`` out of what the kernels get."""
        if self._union_of(consts):
            cls = self.builtin[consts.kind]
            at, n = self._layout()[cls]
            return cls.Consts(*consts.values[at:at + n])
        return consts.consts

    def dispatch(self, k, fn: str, args: str, result):
        """The compiled dispatch of ``fn`` on the type of ``k``, generated: one call for a
        user's part, a branch on ``k.kind`` over ddmr's own (each a call of its function
        compiled on its own, :meth:`_unit`; inlined for :attr:`Inline`). ``result(cls)`` is the
        expression returned from ``r``, what ``cls``'s function returned."""
        cls = getattr(k, "instance_class", None)
        called = cls is self.Builtin and self.Inline is not None
        if cls is self.Builtin or (cls is not None and cls is self.Inline):
            parts = list(self.builtin)
        elif cls is self.One and getattr(k.types[1], "instance_class", None) in self.by_consts:
            parts = [self.by_consts[k.types[1].instance_class]]
        else:
            from numba.core.errors import TypingError
            raise TypingError(f"not the Consts of a registered {self.what}: {k}")
        ns: dict[str, Any] = {}
        lines = [f"def f(k, {args}):"]
        for j, part in enumerate(parts):
            ns[f"F{j}"], ns[f"C{j}"] = self._unit(part, fn) if called else getattr(part, fn), part.Consts
            if cls is not self.One:
                at, n = self._layout()[part]
                own = f"C{j}(" + ", ".join(f"k.values[{at + m}]" for m in range(n)) + ")"
                lines.append("    else:" if j == len(parts) - 1 else f"    {'if' if j == 0 else 'elif'} k.kind == {j}:")
                pad = "        "
            else:
                own, pad = "k.consts", "    "
            lines.append(f"{pad}r = F{j}({own}, {args})")
            lines.append(f"{pad}return {result(part)}")
        exec("\n".join(lines) + "\n", ns)
        return ns["f"]

    def _unit(self, part, fn: str):
        """``part``'s function ``fn`` compiled on its own (cached with ddmr), to be called:
        compiled once for every kernel that calls it."""
        key = (part, fn)
        if key not in self._units:
            from .._jit import jit
            self._units[key] = jit(getattr(part, fn).py_func)       # (numba is imported: a dispatcher)
        return self._units[key]


LOOPS = Family("velocity loop", VelocityLoop, ("law", "init"), BuiltinLoops, OneLoop, inline_type=InlineLoops)
# Each tracking law is a type of its own to the kernels, not a branch of one union: inlined
# into the SIMD lanes, a branch over four laws had LLVM compute all four in every lane
# (a 10,000-run batch 1.5x slower, a cold compile 2-3x longer). The kernels for KBBC are
# ddmr's cached ones; another law gets cached copies the first time it runs
# (:mod:`ddmr.sim.kernels`).
TRACKING = Family("tracking law", TrackingLaw, ("law",), BuiltinLaws, OneLaw, union=False)
FAMILIES = (LOOPS, TRACKING)

#: ``{name: class}`` of the velocity loops, ddmr's own first, in their kernel order
REGISTRY = LOOPS.registry
_BY_CONSTS = LOOPS.by_consts
_BUILTIN = LOOPS.builtin
#: ``{name: class}`` of the tracking laws
TRACKING_REGISTRY = TRACKING.registry
register = LOOPS.register
register_tracking = TRACKING.register
get_loop = LOOPS.get
get_tracking = TRACKING.get
kernel_loop_consts = LOOPS.kernel_consts
kernel_tracking_consts = TRACKING.kernel_consts
loop_of = LOOPS.of
tracking_of = TRACKING.of


def loop_title(spec: str) -> str:
    """The short name of ``velocity_loop = spec`` (or of a tracking law) for labels: a
    registered part's ``title`` (``"PID"``, ``"CT"``, ``"KBBC"``), a user's
    ``FILE.py:CLASS`` its class name."""
    if ":" in spec:
        return spec.rpartition(":")[2]
    cls = REGISTRY.get(spec) or TRACKING_REGISTRY.get(spec)
    return (cls.title if cls is not None and cls.title else spec.upper())
