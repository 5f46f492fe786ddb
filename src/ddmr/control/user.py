"""A user's own velocity loop or tracking law, named in a scenario as ``"FILE.py:CLASS"``
(``controller.velocity_loop``, ``controller.tracking``).

A scenario that names one is code, as a script is: the commands that simulate import the
file (saying so on stderr, ``ddmr: loading user code FILE``, where the command line asked
for it) and check its law before anything is made (:func:`check_law`). What a reader of
results needs of it (its name, title, parameters, the hash of its file) is stored in the
results when they are written (:func:`plugin_info`), so that nothing that reads results
ever imports it (:func:`loaded_info` only looks at a file already imported).
"""

from __future__ import annotations

import dis
import hashlib
import importlib.util
import math
import sys
from pathlib import Path

from .protocol import LOOPS, TRACKING, TrackingLaw, VelocityLoop

_LOADED: dict[str, type] = {}
_CHECKED: set = set()

#: what a law returns
LAW_RETURNS = "(u_R, u_L, rates, sigma_1, sigma_2)"
TRACKING_RETURNS = "(e_x, e_y, e_theta, v_c, omega_c, v_c_dot, omega_c_dot, V)"


def absolute_spec(spec: str, base_dir: Path | str) -> str:
    """``FILE.py:CLASS`` with ``FILE`` made absolute against ``base_dir`` (a loop name as it is)."""
    if ":" not in spec:
        return spec
    file, _, name = spec.rpartition(":")
    return f"{(Path(base_dir) / file).resolve()}:{name}"


def check_spec(spec: str) -> None:
    """``ValueError`` (one line) unless ``spec`` has the form ``FILE.py:CLASS``; reads nothing."""
    file, _, name = spec.rpartition(":")
    if not file.endswith(".py") or not name.isidentifier():
        raise ValueError(f"{spec!r}: expected FILE.py:CLASS, e.g. \"my_loop.py:MyLoop\"")


def _announce(path: Path) -> None:
    import ddmr
    if getattr(ddmr, "ANNOUNCE_USER_CODE", False):
        print(f"ddmr: loading user code {path}", file=sys.stderr, flush=True)


def resolve_loop(spec: str, base_dir: Path | None) -> type[VelocityLoop]:
    """The loop class of ``velocity_loop = spec``: a registered name, or ``FILE.py:CLASS``
    (``FILE`` relative to ``base_dir``, or absolute), imported and registered. ``ValueError``
    (one line, naming the file or the class) otherwise: a file that raises or calls
    ``sys.exit`` as it is imported included.

    Importing runs the user's file: only the commands that simulate (and ``ddmr validate``)
    call this, on a scenario the user gave; nothing that reads results does."""
    return _resolve(spec, base_dir, LOOPS)


def resolve_tracking(spec: str, base_dir: Path | None) -> type[TrackingLaw]:
    """:func:`resolve_loop` for ``tracking = spec``: a registered tracking law, or a user's
    ``FILE.py:CLASS`` (a :class:`ddmr.control.TrackingLaw`), imported and registered."""
    return _resolve(spec, base_dir, TRACKING)


def _resolve(spec: str, base_dir: Path | None, family):
    if ":" not in spec:
        return family.get(spec)         # a loaded user's part is registered under its name too
    what = "loop" if family is LOOPS else family.what
    file, _, name = spec.rpartition(":")
    path = Path(file) if base_dir is None else Path(base_dir) / file
    key = f"{path.resolve()}:{name}"
    if key in _LOADED:
        cls = _LOADED[key]
        if family.registry.get(cls.name) is not cls:     # another file's part of that name resolved since
            family.register(cls)
        return cls
    check_spec(spec)
    from .._files import FileReadError, open_regular
    try:
        open_regular(path, "a Python file").close()     # a FIFO or a device is refused unread
    except FileReadError as exc:
        raise ValueError(f"{spec!r}: no such file {path}" if exc.kind == "missing" else
                         f"{spec!r}: {path} {exc.reason}") from None
    resolved = path.resolve()
    module_name = "ddmr_user_" + path.stem + "_" + hashlib.sha256(str(resolved).encode()).hexdigest()[:12]
    module = sys.modules.get(module_name)
    if module is None:
        _announce(resolved)
        loader = importlib.util.spec_from_file_location(module_name, path)
        module = importlib.util.module_from_spec(loader)
        sys.modules[module_name] = module
        try:
            loader.loader.exec_module(module)
        except KeyboardInterrupt:
            del sys.modules[module_name]
            raise
        except SystemExit as exc:       # the user's file: one line, and never the command's exit
            del sys.modules[module_name]
            raise ValueError(f"{spec!r}: importing {path} called sys.exit({exc.code!r}); a {what}'s file "
                             f"must only define and register its {what}") from None
        except BaseException as exc:  # noqa: BLE001 - the user's file: one line, not a traceback
            del sys.modules[module_name]
            what = " ".join(str(exc).split()) or "(no message)"
            raise ValueError(f"{spec!r}: importing {path} failed: {exc.__class__.__name__}: {what}") from None
    cls = getattr(module, name, None)
    if cls is None:
        raise ValueError(f"{spec!r}: {path} defines no {name!r}")
    if not (isinstance(cls, type) and issubclass(cls, family.base)):
        raise ValueError(f"{spec!r}: {name} is not a ddmr.control.{family.base.__name__}")
    if family.registry.get(getattr(cls, "name", None)) is not cls:
        try:
            family.register(cls)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{spec!r}: {exc}") from None
    _LOADED[key] = cls
    return cls


# ---------------------------------------------------------------- what results keep of it

def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def plugin_info(cls) -> dict | None:
    """What a reader of results needs of a user's loop or tracking law ``cls`` (None for one of ddmr's):
    its ``spec`` (``FILE.py:CLASS``, the file absolute), ``name`` (its scenario section),
    ``title``, ``summary``, ``state``, ``file`` and its ``sha256``, and its ``parameters``
    (``{field: {unit, symbol, description, default}}``). Plain JSON, written into a run's
    ``metadata.json`` (``plugin``)."""
    import inspect

    from .._params import declarations
    if getattr(cls, "builtin", False):
        return None
    try:
        file = Path(inspect.getfile(cls)).resolve()
    except (TypeError, OSError):
        file = None
    params = {}
    for field, d in declarations(cls).items():
        if not d["section"]:
            continue
        default = d["default"]
        if not (default is None or isinstance(default, (bool, int, float, str))) or \
                (isinstance(default, float) and not math.isfinite(default)):
            default = repr(default)
        params[field] = dict(unit=d.get("unit") or "", symbol=d.get("symbol") or "",
                             description=d.get("description") or "", default=default)
    return dict(spec=f"{file}:{cls.__name__}" if file else cls.__name__, name=cls.name, title=cls.title or "",
                summary=cls.summary or "", state=list(getattr(cls, "state", ())), file=str(file) if file else None,
                sha256=_sha256(file) if file else None, parameters=params)


def loaded_info(spec: str) -> dict | None:
    """:func:`plugin_info` of ``spec`` (``FILE.py:CLASS``, the file absolute) where this
    process has already imported it; None otherwise. Never imports anything."""
    cls = _LOADED.get(spec)
    return plugin_info(cls) if cls is not None else None


# ---------------------------------------------------------------- checking its law

def _where(cls) -> str:
    import inspect
    try:
        file = Path(inspect.getfile(cls)).name
    except (TypeError, OSError):
        file = "?"
    return f"{file}:{cls.__name__}"


def _plain(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _raises(fn) -> tuple[str, int] | None:
    """``(what, line)`` of the first ``raise`` or ``assert`` in the Python code of the compiled
    function ``fn`` or of a compiled function of the same file that it calls; None if none."""
    seen, todo = set(), [getattr(fn, "py_func", fn)]
    while todo:
        f = todo.pop()
        code = getattr(f, "__code__", None)
        if code is None or code in seen:
            continue
        seen.add(code)
        line, asserting = code.co_firstlineno, False
        for ins in dis.get_instructions(code):
            if ins.positions is not None and ins.positions.lineno is not None:   # Python >= 3.11
                line = ins.positions.lineno
            if ins.opname == "LOAD_ASSERTION_ERROR":
                asserting = True
            elif ins.opname == "RAISE_VARARGS":
                return ("asserts" if asserting else "raises"), line
            elif ins.opname == "LOAD_GLOBAL":
                py = getattr(f.__globals__.get(ins.argval), "py_func", None)
                if getattr(py, "__code__", None) is not None and py.__code__.co_filename == code.co_filename:
                    todo.append(py)
    return None


def _numba_problem(exc: BaseException) -> str:
    """numba's (many-line) error as one line: its first own line and where in the user's file."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    skip = ("Failed in nopython mode pipeline", "During:", "Enable logging", "This error may have",
            "No implementation of function", "There are ", "^", "- Of which", "Rejected as",
            "- Resolution failure", "raised from", "reported from", "Known signatures", "*", "- argument")
    text = [ln for ln in lines if not ln.startswith(skip) and not ln.startswith("File ") and ln != "(see traceback)"]
    files = [ln for ln in lines if ln.startswith("File ")]
    where = ""
    if files:
        ref = files[-1]
        try:
            name = ref.split('"')[1]
            line = ref.rsplit("line", 1)[1].strip(" :")
            where = f" ({Path(name).name}, line {line})"
        except IndexError:
            pass
    head = text[0] if text else exc.__class__.__name__
    return (head[:300] + where).rstrip()


def _is_compiled(fn) -> bool:
    from numba.core.dispatcher import Dispatcher
    from numba.core import config
    return bool(config.DISABLE_JIT) or isinstance(fn, Dispatcher)


def check_law(controller, nominal, *, period_s: float, limits=None) -> None:
    """Compile the law and init of a user's velocity loop (``controller.velocity``), and the
    law of a user's tracking law (``controller.kinematic``), for the
    types the engines give them and evaluate them on one sample, through the single-run
    engine's own kernels (what ``ddmr run`` calls each control period): ``ValueError``, one
    line naming the file, the class and what is wrong (a law that is not compiled, returns
    the wrong number of values or rates, does not compile, or raises). Once per process and
    kernel type; a law that returns NaN passes (the run then diverges, as any run may).
    Nothing for one of ddmr's own loops."""
    import numpy as np

    from .._jit import ready
    from ..control.tracking import N_CTRL_STATE, N_INFO
    from ..model.plant import N_MEASURED, N_STATE, OMEGA, V
    from ..sim.kernels import kernel_key, kernels
    loop, law = controller.velocity, controller.kinematic
    cls = type(loop)
    if getattr(cls, "builtin", False) and getattr(type(law), "builtin", False):
        return
    ready()                                   # ddmr's own kernels, the user's law with them
    cc = controller.consts(nominal, limits=limits, period_s=period_s)
    key = kernel_key(cc)
    if key in _CHECKED:
        return
    # one sample: moving at 0.1 m/s, turning, slightly off the path; the measured state a
    # tuple and the controller's state an array, as the single-run engine gives them
    z = np.zeros(N_STATE + N_CTRL_STATE)
    z[1], z[V], z[OMEGA] = 0.01, 0.1, 0.05
    measured = tuple(float(v) for v in z[:N_MEASURED])
    pn = nominal.consts()
    parts = []
    if not getattr(cls, "builtin", False):
        k = loop.kernel_consts(nominal)
        parts.append((cls, (("init", (k, 0.1, 0.05), len(cls.state), None),
                            ("law", (k, measured, 0.1, 0.05, 0.0, 0.0, z[N_STATE:], pn, float(cc.u_max)), 5,
                             len(cls.state)))))
    if not getattr(type(law), "builtin", False):
        ref = (0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0)
        parts.append((type(law), (("law", (law.kernel_consts(nominal), measured, ref), 8, None),)))
    for part, checks in parts:
        where = _where(part)
        for fn in ("law", "init")[:len(checks)]:           # (the law first, as its message has always come)
            f = getattr(part, fn)
            if not _is_compiled(f):
                raise ValueError(f"{where}: {fn} is a plain Python function, not a compiled one: decorate it with "
                                 "numba.njit(inline=\"always\", error_model=\"numpy\") (docs/extending.md)")
            raised = _raises(f)
            if raised is not None:
                raise ValueError(f"{where}: {fn} {raised[0]} (line {raised[1]}): a compiled law must not raise, it "
                                 "would stop every run of a sweep; return math.nan instead (the run then diverges)")
        for fn, args, n, rates in checks:
            try:
                out = getattr(part, fn)(*args)
            except Exception as exc:  # noqa: BLE001 - the user's law: one line
                raise ValueError(f"{where}: {fn} {_failure(exc)}") from None
            if issubclass(part, VelocityLoop):
                _check_returns(where, fn, out, n, rates, part.state)
            elif not (isinstance(out, tuple) and len(out) == n and all(_plain(v) for v in out)):
                got = f"{len(out)} values" if isinstance(out, tuple) else type(out).__name__
                raise ValueError(f"{where}: law returns {got}, expected a tuple of {n} floats {TRACKING_RETURNS}")
    where = _where(cls if not getattr(cls, "builtin", False) else type(law))
    # the engine's own path: its kernels for this controller (cached, and those `ddmr run`
    # calls): the controller's initial state, then one control sample as each period has it
    try:
        kern = kernels(cc)
        ref = np.zeros(7)
        ref[3] = 0.1
        kern["controller_init"](z[:N_STATE], ref, cc, z[N_STATE:])
        kern["_sample"](z[:N_STATE], 0, np.zeros(5), 0, np.zeros(2), float(period_s), pn, pn, z[N_STATE:], ref,
                        cc, np.zeros(N_CTRL_STATE), np.zeros(N_INFO))
    except Exception as exc:  # noqa: BLE001 - a law that compiled alone but not in the kernels
        raise ValueError(f"{where}: the single-run engine with this controller {_failure(exc)}") from None
    _CHECKED.add(key)


def _failure(exc: BaseException) -> str:
    """What went wrong when compiling or evaluating: ``"does not compile: ..."`` or ``"raised ..."``."""
    from numba.core.errors import NumbaError
    if isinstance(exc, NumbaError):
        return f"does not compile: {_numba_problem(exc)}"
    what = " ".join(str(exc).split())
    return f"raised {exc.__class__.__name__} on one sample{': ' + what if what else ''}"


def _check_returns(where: str, fn: str, out, n: int, rates: int | None, state) -> None:
    slots = f"one per state slot: {', '.join(state)}" if state else "it has no state slots"
    if fn == "init":
        if not isinstance(out, tuple) or len(out) != n or not all(_plain(v) for v in out):
            got = f"{len(out)} values" if isinstance(out, tuple) else type(out).__name__
            raise ValueError(f"{where}: init returns {got}, expected a tuple of {n} floats ({slots})")
        return
    if not isinstance(out, tuple):
        raise ValueError(f"{where}: law returns {type(out).__name__}, expected a tuple of {n} {LAW_RETURNS}")
    if len(out) != n:
        raise ValueError(f"{where}: law returns {len(out)} values, expected {n} {LAW_RETURNS}")
    if not isinstance(out[2], tuple) or not all(_plain(v) for v in out[2]):
        raise ValueError(f"{where}: law returns rates of type {type(out[2]).__name__}, expected a tuple of "
                         f"{rates} floats ({slots})")
    if len(out[2]) != rates:
        raise ValueError(f"{where}: law returns {len(out[2])} rates, expected {rates} ({slots})")
    for i in (0, 1, 3, 4):
        if not _plain(out[i]):
            name = ("u_R", "u_L", "rates", "sigma_1", "sigma_2")[i]
            raise ValueError(f"{where}: law returns {type(out[i]).__name__} for {name}, expected a float")
