"""The velocity-loop protocol (ddmr.control.protocol, ddmr.control.user): what register()
refuses and why, what a scenario's FILE.py:CLASS may name, and the labels."""

import dataclasses
from typing import NamedTuple

import pytest

from ddmr.control import VelocityLoop, param, register
from ddmr.control import protocol
from ddmr.control.user import resolve_loop


@pytest.fixture(autouse=True)
def _registry_as_it_was():
    saved = [(d, dict(d)) for d in (protocol.REGISTRY, protocol._BY_CONSTS)]
    yield
    for d, before in saved:
        d.clear()
        d.update(before)


def _law(k, s, e_v, e_w, vcd, wcd, xc, pn, u_max):     # never compiled here
    return 0.0, 0.0, (0.0,) * 6, 0.0, 0.0


def _loop(**attrs):
    """A loop class with the given class attributes (the law and init unless overridden)."""
    body = {"name": "probe", "law": _law, "init": _law, "__annotations__": {"gain": float},
            "gain": param(1.0, unit="1/s", gt=0.0, description="a gain")}
    body.update(attrs)
    return dataclasses.dataclass(frozen=True, kw_only=True)(type("Probe", (VelocityLoop,), body))


def test_ddmr_registers_its_four_loops_in_kernel_order():
    assert list(protocol.REGISTRY)[:4] == ["pid", "smc", "sta", "computed_torque"]
    assert [protocol.loop_title(n) for n in ("pid", "smc", "sta", "computed_torque")] == ["PID", "SMC", "STA", "CT"]
    assert protocol.loop_title("/home/me/loops.py:MyLoop") == "MyLoop"


def test_a_complete_loop_registers_and_gets_its_consts():
    cls = register(_loop())
    assert protocol.get_loop("probe") is cls
    assert cls.Consts._fields == ("gain",)
    assert cls(gain=2.0).kernel_consts(None) == cls.Consts(gain=2.0)
    with pytest.raises(ValueError, match="gain"):
        cls(gain=-1.0)                      # the declared bound is checked


@pytest.mark.parametrize(("attrs", "message"), [
    (dict(name="Not Valid"), "`name` must be a lower-case identifier, got 'Not Valid'"),
    (dict(name="pid"), "the name 'pid' is taken"),
    (dict(name="kinematic"), "the name 'kinematic' is taken"),
    (dict(state=tuple("abcdefg")), "`state` must be at most 6 names"),
    (dict(law=None), "needs a compiled `law`"),
    (dict(init=None), "needs a compiled `init`"),
    (dict(__annotations__={"mode": str}, gain=None, mode="x"), "needs numeric parameters or a `Consts` NamedTuple"),
])
def test_register_says_what_is_missing(attrs, message):
    with pytest.raises((TypeError, ValueError), match=message.replace("(", r"\(").replace("`", "`")):
        register(_loop(**attrs))
    assert "probe" not in protocol.REGISTRY


def test_register_refuses_what_is_not_a_loop_dataclass():
    with pytest.raises(TypeError, match="must subclass ddmr.control.VelocityLoop"):
        register(type("Plain", (), {}))
    with pytest.raises(TypeError, match="must be a dataclass"):
        register(type("NoDataclass", (VelocityLoop,), {"name": "probe", "law": _law, "init": _law}))


def test_a_declared_consts_is_kept():
    class Mine(NamedTuple):
        a: float

    cls = register(_loop(Consts=Mine, kernel_values=lambda self, nominal: {"a": 3.0}))
    assert cls().kernel_consts(None) == Mine(a=3.0)


@pytest.mark.parametrize(("source", "spec", "message"), [
    (None, "missing.py:Loop", "no such file"),
    ("x = 1\n", "loop.txt:Loop", "expected FILE.py:CLASS"),
    ("x = 1\n", "loop.py:Loop", "defines no 'Loop'"),
    ("class Loop:\n    pass\n", "loop.py:Loop", "Loop is not a ddmr.control.VelocityLoop"),
    ("raise RuntimeError('boom')\n", "loop.py:Loop", "importing .*loop.py failed: RuntimeError: boom"),
])
def test_a_scenarios_file_and_class_are_one_line_errors(tmp_path, source, spec, message):
    if source is not None:
        (tmp_path / spec.partition(":")[0]).write_text(source)
    with pytest.raises(ValueError, match=message) as err:
        resolve_loop(spec, tmp_path)
    assert "\n" not in str(err.value) and spec in str(err.value)


def test_every_parts_consts_is_importable_by_name():
    # numba's cache pickles the kernels' argument types: a Consts it cannot find by name is
    # pickled by value, a new class at each load that never matches the cached key
    import pickle
    for cls in [*protocol.REGISTRY.values(), *protocol.TRACKING_REGISTRY.values()]:
        assert pickle.loads(pickle.dumps(cls.Consts)) is cls.Consts, cls
