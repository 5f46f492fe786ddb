"""The ``[controller]`` section: the tracking law and the velocity loop that run, each with its
own table (generated from the classes' parameter declarations), or a user's loop."""

from __future__ import annotations

import math
from pathlib import Path

from pydantic import ConfigDict, Field, ValidationError, ValidationInfo, create_model, field_validator, model_validator

from .sections import Section, section_model


def _controller_model():
    from ...control.protocol import REGISTRY, TRACKING_REGISTRY
    laws = {cls.section_key(): cls for cls in TRACKING_REGISTRY.values() if cls.builtin}
    loops = {name: cls for name, cls in REGISTRY.items() if cls.builtin}
    fields = {key: (section_model(cls), Field(default_factory=section_model(cls),
                                              description=f"{cls.title}: {cls.summary}"))
              for key, cls in {**laws, **loops}.items()}
    return create_model("Controller", __base__=_ControllerBase, __doc__=(
        "A tracking law outside (kinematic backstepping by default), a velocity loop inside."), **fields)


def _allow_code(info: ValidationInfo) -> bool:
    """Whether this validation may import a user's loop (not where results are read)."""
    return bool((info.context or {}).get("allow_code", True))


def _part(v: str, info: ValidationInfo, resolve) -> str:
    """A part's name, or a user's ``FILE.py:CLASS`` made absolute; ``resolve(v, base_dir)``
    imports it, except where the context says ``allow_code = False`` (reading results): then
    only the form of ``FILE.py:CLASS`` is checked."""
    from ...control.user import absolute_spec, check_spec
    base = Path((info.context or {}).get("base_dir", "."))
    if ":" in v and not _allow_code(info):
        check_spec(v)
    else:
        resolve(v, base)
    return absolute_spec(v, base)


def _plain_data(where: str, node, depth: int) -> None:
    """``ValueError`` naming the key unless ``node`` is plain data: finite numbers, strings,
    booleans, and tables and lists of them, nested at most 3 levels."""
    if isinstance(node, bool) or (isinstance(node, str) and len(node) <= 1000):
        return
    if isinstance(node, (int, float)):
        if isinstance(node, float) and not math.isfinite(node):
            raise ValueError(f"{where}: expected a finite number, got {node!r}")
        return
    if isinstance(node, (dict, list)) and depth < 3:
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for key, value in items:
            _plain_data(f"{where}.{key}" if isinstance(node, dict) else f"{where}[{key}]", value, depth + 1)
        return
    shown = type(node).__name__ if not isinstance(node, str) else f"a string of {len(node):,} characters"
    raise ValueError(f"{where}: expected a number, a string or a boolean (a loop's parameter), got {shown}")


class _ControllerBase(Section):
    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False, validate_default=True, strict=False)

    velocity_loop: str = Field("pid", description=(
        "which velocity loop runs: one of ddmr's (pid, smc, sta, computed_torque; none: ideal velocity tracking, "
        "with actuator.kind = \"velocity\") or a user's own, "
        "\"FILE.py:CLASS\" (the file relative to the scenario file; its parameters in [controller.NAME], "
        "NAME its class's `name`; docs/extending.md)"))
    tracking: str = Field("kbbc", description=(
        "which tracking law turns the pose error into (v_c, omega_c): kbbc (kinematic backstepping, the paper's; "
        "its gains in [controller.kinematic]), ramsete, ltv_lqr, pure_pursuit, nmpc (each in [controller.NAME]; "
        "nmpc runs only in the single-run engine, not in a sweep; docs/controllers.md) or a user's own, "
        "\"FILE.py:CLASS\" (the file relative to the scenario file; its parameters in [controller.NAME], NAME its "
        "class's `name`; docs/extending.md)"))

    @field_validator("tracking")
    @classmethod
    def _known_tracking(cls, v, info: ValidationInfo):
        """A tracking law's name, or a user's ``FILE.py:CLASS`` (as :meth:`_known_loop`)."""
        from ...control.user import resolve_tracking
        return _part(v, info, resolve_tracking)

    @field_validator("velocity_loop")
    @classmethod
    def _known_loop(cls, v, info: ValidationInfo):
        """A loop name, or a user's ``FILE.py:CLASS``, imported and made absolute (so that
        the resolved scenario, a run's results and a sweep's workers find the file). Where
        the context says ``allow_code = False`` (reading results), a user's file is never
        imported: only the form of ``FILE.py:CLASS`` is checked."""
        from ...control.user import resolve_loop
        return _part(v, info, resolve_loop)

    def _users(self) -> str:
        """``velocity_loop = ...`` and/or ``tracking = ...``: the user's parts that run, for messages."""
        specs = {"velocity_loop": self.velocity_loop, "tracking": self.tracking}
        shown = [f"{k} = {v!r}" for k, v in specs.items() if ":" in v]
        return ", ".join(shown) or f"velocity_loop = {self.velocity_loop!r}"

    @model_validator(mode="after")
    def _user_section(self, info: ValidationInfo):
        from ...control.user import resolve_loop, resolve_tracking
        users = [v for v in (self.velocity_loop, self.tracking) if ":" in v]
        if users and not _allow_code(info):
            return self._user_section_as_data(len(users))
        base = Path((info.context or {}).get("base_dir", "."))
        owns = {}                               # section -> the user's part it belongs to
        loop = resolve_loop(self.velocity_loop, base)
        law = resolve_tracking(self.tracking, base)
        for part, key in ((loop, loop.name), (law, law.section_key())):
            if not part.builtin:
                owns[key] = part
        extra = dict(self.__pydantic_extra__ or {})
        unknown = [k for k in extra if k not in owns]
        if unknown:
            what = "velocity loop" if ":" not in self.tracking else "user's parts"
            raise ValueError(f"controller.{unknown[0]}: unknown key (check its spelling, or that it is the section "
                             f"of the {what} that runs: {self._users()})")
        for own, part in owns.items():
            try:
                section = section_model(part).model_validate(extra.get(own, {}), context=info.context)
            except ValidationError as exc:
                err = exc.errors()[0]
                where = ".".join(str(p) for p in err["loc"])
                got = f" (got {err['input']!r})" if "input" in err and err["type"] != "missing" else ""
                raise ValueError(f"controller.{own}{'.' + where if where else ''}: {err['msg']}{got}") from None
            self.__pydantic_extra__[own] = section
        return self

    def _user_section_as_data(self, n_users: int = 1):
        """The user's parts left unimported (reading results): their sections, the tables that
        are not ddmr's (one per user's part), checked as plain data (numbers, strings, booleans;
        tables and lists of them)."""
        extra = dict(self.__pydantic_extra__ or {})
        what = "the section of the velocity loop" if n_users == 1 and ":" in self.velocity_loop \
            else "the sections of the user's parts"
        if len(extra) > n_users:
            raise ValueError(f"controller.{sorted(extra)[n_users]}: unknown key (only {what} that runs, "
                             f"{self._users()}, may be here)")
        for own, section in extra.items():
            if not isinstance(section, dict):
                raise ValueError(f"controller.{own}: expected a table (the parameters of {self._users()}), "
                                 f"got {type(section).__name__}")
            _plain_data(f"controller.{own}", section, 0)
        return self

    @property
    def loop_class(self):
        """The class of the velocity loop that runs."""
        from ...control.user import resolve_loop
        return resolve_loop(self.velocity_loop, None)

    def loop_section(self):
        """The validated section of the velocity loop that runs."""
        return getattr(self, self.loop_class.name)

    @property
    def tracking_class(self):
        """The class of the tracking law that runs (a user's imported: only where code may run)."""
        from ...control.user import resolve_tracking
        return resolve_tracking(self.tracking, None)

    def tracking_section(self):
        """The validated section of the tracking law that runs."""
        return getattr(self, self.tracking_class.section_key())


Controller = _controller_model()
