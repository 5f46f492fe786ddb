"""The one place that decides how kernels are compiled.

Every physics and control kernel is a plain Python function on floats and small
arrays, compiled with numba. ``error_model="numpy"`` lets a diverging run produce
``inf``/``nan`` (which the engine detects and reports) instead of raising inside the
compiled loop. ``cache=True`` keeps the machine code across processes. The small
kernels are inlined into their callers (``inline="always"``, at numba's IR level):
called through numba's calling convention instead, a plant right-hand side costs
about 3.5 times as much.
Set ``NUMBA_DISABLE_JIT=1`` to run the very same functions as pure Python.

numba itself is imported only when a kernel is first needed (:func:`ready`), so that the
commands that compile nothing (``ddmr validate``, ``ddmr schema``) start without it: until
then :func:`jit` and :func:`jit_inline` return a :class:`Kernel`, which :func:`ready` turns
into numba's dispatcher wherever a module holds it (and a call or an attribute of a
:class:`Kernel` makes it ready). After :func:`ready` they return numba's dispatchers.
"""

import contextlib
import functools
import hashlib
import re
import sys
import warnings
from pathlib import Path

_OPTIONS = dict(cache=True, error_model="numpy")
_KERNELS: list = []          # every Kernel made before ready(), in order
_HOOKS: list = []            # what ready() runs once numba is imported (numba's overloads)
_READY: list = []            # [numba] once ready()


class Kernel:
    """A function to be compiled with numba ``options``; its dispatcher is made by
    :func:`ready` (which a call or any dispatcher attribute triggers)."""

    def __init__(self, py_func, options: dict):
        self.py_func, self.options, self.dispatcher = py_func, options, None
        functools.update_wrapper(self, py_func)

    def __call__(self, *args, **kwargs):
        ready()
        return self.dispatcher(*args, **kwargs)

    def __getattr__(self, name):
        if name.startswith("__") or name in ("py_func", "options", "dispatcher"):
            raise AttributeError(name)
        ready()
        return getattr(self.dispatcher, name)

    def __repr__(self) -> str:
        return f"<ddmr kernel {self.py_func.__qualname__} (not compiled yet)>"


class _LazyNumba:
    """``numba`` for a module's kernels that name it (``numba.prange``): the module itself
    once :func:`ready` has run (which puts it in the place of this stand-in)."""

    def __getattr__(self, name):
        return getattr(ready(), name)


numba = _LazyNumba()


def njit(**options):
    """``numba.njit(**options)``, made when numba is imported (:func:`ready`)."""
    def decorate(fn):
        if _READY:
            return _READY[0].njit(**options)(fn)
        kernel = Kernel(fn, options)
        _KERNELS.append(kernel)
        return kernel
    return decorate


jit = njit(**_OPTIONS)
jit_inline = njit(**_OPTIONS, inline="always")


def on_ready(hook):
    """Run ``hook()`` once numba is imported (now if it is): for numba's registrations
    (``@overload``). Returns ``hook``."""
    if _READY:
        hook()
    else:
        _HOOKS.append(hook)
    return hook


def ready():
    """Import numba (once) and make every :class:`Kernel` numba's dispatcher, in every module
    (and class) that holds it; returns the numba module."""
    if _READY:
        return _READY[0]
    numba_standin = globals()["numba"]
    import numba
    from numba.core.errors import NumbaIRAssumptionWarning
    # numba's pedantic SSA check flags the variables of a function inlined twice over (a
    # controller's law, inlined through the generated dispatch of ddmr.control.protocol); the
    # code is correct (the engines' results are tested bit for bit), the warning is noise.
    warnings.filterwarnings("ignore", category=NumbaIRAssumptionWarning)
    _package_locators()
    made = {id(k): numba.njit(**k.options)(k.py_func) for k in _KERNELS}
    for k in _KERNELS:
        k.dispatcher = made[id(k)]
    _READY.append(numba)
    for hook in _HOOKS:
        hook()
    _HOOKS.clear()
    for module in list(sys.modules.values()):
        space = getattr(module, "__dict__", None)
        if not isinstance(space, dict):
            continue
        for name, value in list(space.items()):
            if isinstance(value, Kernel):
                space[name] = value.dispatcher
            elif value is numba_standin:
                space[name] = numba
            elif isinstance(value, type) and getattr(value, "__module__", None) == module.__name__:
                for attr, v in list(vars(value).items()):
                    if isinstance(v, Kernel):
                        setattr(value, attr, v.dispatcher)
    _KERNELS.clear()
    return numba


def source_hash(root: Path | None = None) -> bytes:
    """SHA-256 of the ``.py`` files under ``root`` (default: the ddmr package, hashed once per
    process) that can hold compiled code, those that import ``numba`` or ``ddmr._jit``
    (:data:`_COMPILED`): their paths and contents. (A file that imports neither, the CLI's or
    a report's, cannot be inside a kernel, even where a comment names numba: an edit to it
    recompiles nothing.)"""
    if root is None and _HASH:
        return _HASH[0]
    digest = hashlib.sha256()
    base = _PACKAGE if root is None else Path(root)
    for path in sorted(base.rglob("*.py")):
        text = path.read_bytes()
        if _COMPILED.search(text):
            digest.update(path.relative_to(base).as_posix().encode() + b"\0" + text)
    if root is None:
        _HASH.append(digest.digest())
    return digest.digest()


_PACKAGE = Path(__file__).resolve().parent
#: An import of numba or of ``ddmr._jit``: what a file needs to define compiled code.
_COMPILED = re.compile(rb"^[ \t]*(from[ \t]+[.\w]*_jit[ \t]+import|import[ \t]+numba|from[ \t]+numba[.\w]*[ \t]+import)",
                       re.M)
_HASH: list[bytes] = []


def _package_locators() -> None:
    """Make numba's cache of every ddmr kernel stale when ANY ddmr source file changes.

    numba stamps a cached function with its own file only, and inlined callees from other
    files are compiled into it: an upgrade (or an edit) that changed only a callee's file
    would load stale machine code, silently. Each of numba's file-backed locators gets a
    twin, first in the list, for the functions of ddmr's files: the same cache directory,
    stamped with :func:`source_hash` (of every file that can hold compiled code) instead."""
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
    mixin = getattr(caching, "_SourceFileBackedLocatorMixin", object)
    twins = []
    for base in impl._locator_classes:
        if not (isinstance(base, type) and issubclass(base, mixin)) or getattr(base, "_ddmr", False):
            continue

        class Twin(base):
            _ddmr = True

            def get_source_stamp(self):
                return ("ddmr", source_hash())

            @classmethod
            def from_function(cls, py_func, py_file):
                try:
                    inside = Path(py_file).resolve().is_relative_to(_PACKAGE)
                except (OSError, ValueError):
                    inside = False
                return super().from_function(py_func, py_file) if inside else None

        Twin.__name__ = Twin.__qualname__ = f"Ddmr{base.__name__}"
        twins.append(Twin)
    impl._locator_classes[:0] = twins




def copies(dispatchers: dict, overrides: dict | None = None, cache_dir=None) -> dict:
    """Copies of the compiled functions ``{name: dispatcher}`` that call each other's copies
    wherever one calls another by its ``name``, and see ``overrides`` ({global name: value})
    for the globals of those names they read. For kernels specialised on a user's
    controller.

    numba's cache keys a function on its own source file, so the copies of a kernel cannot
    share its cache: an edit to the user's law would be missed. With ``cache_dir`` (a
    directory that stands for one version of the user's file and of ddmr's), each copy is
    cached as if it were defined in ``cache_dir/<its module's file name>`` (a stub written
    once), so a later process with the same files loads it instead of compiling; without,
    the copies are compiled afresh in each process."""
    import types

    numba = ready()
    spaces: dict[int, dict] = {}
    out = {}
    for name, d in dispatchers.items():
        f = d.py_func
        code = f.__code__
        options = {k: v for k, v in d.targetoptions.items() if k != "nopython"}
        if cache_dir is not None and not code.co_filename.startswith("<"):   # not one made by exec
            stub = Path(cache_dir) / Path(code.co_filename).name
            with contextlib.suppress(FileExistsError), open(stub, "x") as fh:   # once: its stamp keys the cache
                fh.write(f"# ddmr: stands for {code.co_filename} in the cache of a user's kernels\n")
            code = code.replace(co_filename=str(stub))
            options["cache"] = True
        space = spaces.setdefault(id(f.__globals__), dict(f.__globals__))
        copy = types.FunctionType(code, space, f.__name__, f.__defaults__, f.__closure__)
        copy.__qualname__ = f.__qualname__
        out[name] = numba.njit(**options)(copy)
    for space in spaces.values():
        for name, value in {**out, **(overrides or {})}.items():
            if name in space:
                space[name] = value
    return out


def will_compile(dispatcher) -> bool:
    """Whether calling ``dispatcher`` will compile it: nothing of it is loaded in this process
    and numba's cache holds nothing of it for this version of ddmr's sources (its index is
    stamped with :func:`source_hash`). False where that cannot be told."""
    if isinstance(dispatcher, Kernel) or dispatcher.overloads:
        return False
    try:
        return not dispatcher._cache._cache_file._load_index()
    except Exception:            # an uncached dispatcher, or a numba whose cache is laid out otherwise
        return False


@contextlib.contextmanager
def compile_notice(dispatcher, what: str = "the simulation kernels"):
    """Around the first call of ``dispatcher``: when it will compile and the command line
    asked for it (``ddmr.ANNOUNCE_COMPILES``), say so on stderr before, and how long it took after."""
    import ddmr
    if not (getattr(ddmr, "ANNOUNCE_COMPILES", False) and will_compile(dispatcher)):
        yield
        return
    import sys
    import time
    print(f"ddmr: compiling {what} for this machine, once: they are cached for later runs "
          "(about 40 s on 2 cores) ...", file=sys.stderr, flush=True)
    start = time.perf_counter()
    yield
    print(f"ddmr: compiled and cached {what} in {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
