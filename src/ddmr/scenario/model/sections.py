"""The scenario's sections: their base and types, the sections made from a class's parameter
declarations (:func:`section_model`), and the robot's own: ``[robot]``, ``[motors]``,
``[supply]``, ``[actuator]`` and ``[plant]``."""

from __future__ import annotations

import dataclasses
import functools
import types as pytypes
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, Strict, create_model, field_validator, model_validator

from ...model.actuator import ACTUATORS
from ...model.mujoco_plant import MujocoSettings
from ...model.params import MotorParams, RobotParams, SupplyParams
from ...model.velocity_lag import VelocityLag  # noqa: F401 (registers the actuator)


class Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False,
                              validate_default=True, strict=False)


# Strict: a number is a TOML number (an integer is fine for a float), a flag a TOML boolean;
# "95" or "yes" are type errors, never silently converted.
Num = Annotated[float, Strict()]
Pos = Annotated[float, Strict(), Field(gt=0)]
NonNeg = Annotated[float, Strict(), Field(ge=0)]
Flag = Annotated[bool, Strict()]


def _annotation(d: dict):
    """The pydantic type of a parameter's declaration (:func:`ddmr._params.param`)."""

    t = d["type"]
    optional = isinstance(t, pytypes.UnionType) and type(None) in t.__args__
    if optional:
        t = next(a for a in t.__args__ if a is not type(None))
    if dataclasses.is_dataclass(t):
        base = section_model(t)
    elif d.get("choices"):
        base = Literal[tuple(d["choices"])]
    elif t is bool:
        base = Flag
    elif t in (float, int):
        bounds = {k: d[k] for k in ("gt", "ge", "lt", "le") if d.get(k) is not None}
        base = Annotated[t, Strict(), Field(**bounds)]
    else:
        base = t
    return base | None if optional or d["default"] is None else base


def _describe(d: dict) -> str:
    head = (f"{d['symbol']}, {d['description']}" if d["description"] else d["symbol"]) if d.get("symbol") \
        else d["description"]
    unit = d.get("unit")
    if unit == "-" and d.get("type") is float and not d.get("choices"):
        return f"{head} [-]"
    return f"{head} [{unit}]" if unit not in (None, "-", "") else head


def section_declarations(cls) -> dict[str, dict]:
    """The declarations (:func:`ddmr._params.param`) of a class's parameters that appear in its
    scenario section (or the class's own ``section_declarations()``)."""
    from ..._params import declarations
    return (cls.section_declarations() if hasattr(cls, "section_declarations")
            else {n: d for n, d in declarations(cls).items() if d["section"]})


def declared_fields(cls, note: str = "") -> dict:
    """The pydantic fields (``{key: (type, Field)}``) of :func:`section_declarations`, each
    description followed by ``note`` (before its unit)."""
    fields = {}
    for key, d in section_declarations(cls).items():
        d = dict(d, description=d["description"] + note) if note else d
        default = d["default"]
        if default is dataclasses.MISSING:
            fields[key] = (_annotation(d), Field(description=_describe(d)))
        else:
            fields[key] = (_annotation(d), Field(default, description=_describe(d)))
    return fields


@functools.cache
def section_model(cls, doc: str | None = None, name: str | None = None, kind: str | None = None,
                  base: type[Section] = Section) -> type[Section]:
    """The scenario section (a subclass of ``base``) of a class of parameters (a controller, a
    robot, a motor, a trajectory), generated from its declarations (:func:`declared_fields`);
    with ``kind``, a first field ``kind`` that must be it (the key that picks one table of a
    union)."""
    fields = {} if kind is None else {"kind": (Literal[kind], ...)}
    fields.update(declared_fields(cls))
    doc = doc or getattr(cls, "summary", "") or (cls.__doc__ or "").strip().splitlines()[0]
    return create_model(name or f"{cls.__name__}Section", __base__=base, __doc__=doc, **fields)


def _actuator_fields() -> dict:
    """Every registered actuator's own parameters, each said to be that kind's."""
    fields = {}
    for name, cls in ACTUATORS.items():
        for key, field in declared_fields(cls, f" (kind = {name})").items():
            if key in fields:
                raise TypeError(f"two actuators declare `{key}`; the second is {name!r}")
            fields[key] = field
    return fields


class _Actuator(Section):
    def make(self, motor: MotorParams, supply: SupplyParams):
        """The actuator model of ``kind`` with this section's parameters of it (and, where the
        model has them, the ``motor`` and the ``supply``)."""
        cls = ACTUATORS[self.kind]
        parts = {"motor": motor, "supply": supply}
        given = {f.name: parts[f.name] for f in dataclasses.fields(cls) if f.name in parts}
        return cls(**given, **{key: getattr(self, key) for key in section_declarations(cls)})


#: ``[actuator]``: the kind, then every kind's own parameters, generated from the registry.
Actuator = create_model(
    "Actuator", __base__=_Actuator, __doc__="Which actuator model drives the wheels.",
    kind=(Literal[tuple(ACTUATORS)], Field("dc", description="; ".join(
        f"{name}: {cls.summary}" for name, cls in ACTUATORS.items()))),
    **_actuator_fields())


Robot = section_model(RobotParams, "Mass and geometry (paper Table A1).", "Robot")
_MOTORS_DOC = ("DC motors, one per wheel. The defaults are ASSUMED (the paper gives none): a run's metadata.json "
               "and figures state the values used and which were not set.")


class Motors(section_model(MotorParams, _MOTORS_DOC, "MotorKeys")):
    __doc__ = _MOTORS_DOC + " preset names a real motor whose datasheet fills the keys not set here."

    preset: str | None = Field(None, description=(
        "a real motor by name, its maker's figures turned into the keys above that are not set here "
        "(explicit keys win; `ddmr validate` says which came from where): "
        "cim, neo, neo_550, falcon_500, kraken_x60 (bare motors: set gear_ratio), xl430_w250, xm430_w350 "
        "(Dynamixel servos), pololu_37d_30 (gearmotor); see ddmr.model.presets"))

    @field_validator("preset")
    @classmethod
    def _known_preset(cls, name):
        from ...model.presets import get_preset
        if name is not None:
            get_preset(name)                 # ValueError: unknown, with a did-you-mean
        return name

    @model_validator(mode="after")
    def _fill_from_preset(self):
        """The keys not set take the preset's values; ``model_fields_set`` still says which were set."""
        if self.preset is not None:
            from ...model.presets import preset_values
            given = {f: getattr(self, f) for f in self.model_fields_set if f != "preset"}
            for key, value in preset_values(self.preset, given).items():
                object.__setattr__(self, key, value)
        return self

    def params(self) -> dict:
        """The :class:`~ddmr.model.params.MotorParams` fields (all but ``preset``)."""
        return self.model_dump(exclude={"preset"})

    def from_preset(self) -> list[str]:
        """The fields whose values the preset gave (not set in the scenario)."""
        if self.preset is None:
            return []
        from ...model.presets import preset_values
        given = {f: getattr(self, f) for f in self.model_fields_set if f != "preset"}
        return [f for f in preset_values(self.preset, given)]


Supply = section_model(SupplyParams, (
    "The supply behind the motor driver (actuator kind = dc): its voltage is motors.supply_voltage_v, its "
    "internal resistance makes it sag under load; without regeneration the driver dissipates what the motors "
    "feed back."), "Supply")


class _PlantModel(Section):
    def settings(self):
        """The :class:`ddmr.model.mujoco_plant.MujocoSettings`, or None for the reduced model."""
        return None if self.model == "reduced" else MujocoSettings(**self.model_dump(exclude={"model"}))


#: ``[plant]``: the model, then MuJoCo's settings, generated from MujocoSettings' declarations.
PlantModel = create_model(
    "PlantModel", __base__=_PlantModel, __doc__="Which model of the robot's body is simulated.",
    model=(Literal["reduced", "mujoco"], Field("reduced", description=(
        "reduced: the reduced Lagrange dynamics, wheels that never slip (SPEC section 1); mujoco: a MuJoCo "
        "multibody, wheels held by friction on the ground, the same DC motors (single runs only, sampled mode; "
        "pip install mujoco); the section's other keys set up MuJoCo's model"))),
    **declared_fields(MujocoSettings))
