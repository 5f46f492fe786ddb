"""A user's own velocity loop, named in a scenario as ``"FILE.py:CLASS"``."""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path

from .protocol import REGISTRY, VelocityLoop, get_loop, register

_LOADED: dict[str, type] = {}


def absolute_spec(spec: str, base_dir: Path | str) -> str:
    """``FILE.py:CLASS`` with ``FILE`` made absolute against ``base_dir`` (a loop name as it is)."""
    if ":" not in spec:
        return spec
    file, _, name = spec.rpartition(":")
    return f"{(Path(base_dir) / file).resolve()}:{name}"


def resolve_loop(spec: str, base_dir: Path | None) -> type[VelocityLoop]:
    """The loop class of ``velocity_loop = spec``: a registered name, or ``FILE.py:CLASS``
    (``FILE`` relative to ``base_dir``), imported and registered. ``ValueError`` (one line,
    naming the file or the class) otherwise."""
    if ":" not in spec:
        return get_loop(spec)           # a loaded user's loop is registered under its name too
    file, _, name = spec.rpartition(":")
    path = Path(file) if base_dir is None else base_dir / file
    key = f"{path.resolve()}:{name}"
    if key in _LOADED:
        return _LOADED[key]
    if not file.endswith(".py"):
        raise ValueError(f"{spec!r}: expected FILE.py:CLASS, e.g. \"my_loop.py:MyLoop\"")
    if not path.is_file():
        raise ValueError(f"{spec!r}: no such file {path}")
    key = str(path.resolve())
    module_name = "ddmr_user_" + path.stem + "_" + hashlib.sha256(key.encode()).hexdigest()[:12]
    module = sys.modules.get(module_name)
    if module is None:
        loader = importlib.util.spec_from_file_location(module_name, path)
        module = importlib.util.module_from_spec(loader)
        sys.modules[module_name] = module
        try:
            loader.loader.exec_module(module)
        except Exception as exc:  # noqa: BLE001 - the user's file: one line, not a traceback
            del sys.modules[module_name]
            raise ValueError(f"{spec!r}: importing {path} failed: {exc.__class__.__name__}: {exc}") from None
    cls = getattr(module, name, None)
    if cls is None:
        raise ValueError(f"{spec!r}: {path} defines no {name!r}")
    if not (isinstance(cls, type) and issubclass(cls, VelocityLoop)):
        raise ValueError(f"{spec!r}: {name} is not a ddmr.control.VelocityLoop")
    if REGISTRY.get(getattr(cls, "name", None)) is not cls:
        try:
            register(cls)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{spec!r}: {exc}") from None
    _LOADED[key] = cls
    return cls
