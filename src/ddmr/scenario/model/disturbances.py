"""The ``[disturbances]`` section: payloads, model mismatch, sensor noise, encoders, delays and
command limits."""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

from pydantic import Field, Strict, create_model, model_validator

from .sections import Motors, NonNeg, Num, Pos, Robot, Section


class PayloadEvent(Section):
    """A mass put on the chassis during the run; the controller is not told."""

    mass_kg: NonNeg = Field(description="payload mass [kg]")
    time_s: NonNeg = Field(description="when it lands [s]")
    offset_m: Num = Field(0.0, description="ahead of the chassis' centre of mass [m]")
    lateral_offset_m: Num = Field(0.0, description="to the left of the chassis' centre of mass [m]")
    inertia_kgm2: NonNeg | None = Field(None, description="its own yaw inertia about its centre [kg m^2]; "
                                                          "unset: from footprint_m, or 0 (a point mass)")
    footprint_m: tuple[Pos, Pos] | None = Field(None, description="[length, width] of a uniform box: inertia "
                                                                  "m (l^2 + w^2) / 12 [m]")
    landing: Literal["with_robot", "at_rest"] = Field(
        "with_robot", description="with_robot: it moves with the robot as it lands (v, omega continuous; the "
                                  "paper's model); at_rest: dropped from rest, momentum conserved (v and omega "
                                  "drop by M_v/M_v' and M_omega/M_omega')")

    @model_validator(mode="after")
    def _one_inertia(self):
        if self.inertia_kgm2 is not None and self.footprint_m is not None:
            raise ValueError("give inertia_kgm2 or footprint_m, not both")
        return self

    def payload(self):
        """The :class:`ddmr.model.params.Payload` of this event."""
        from ...model.params import Payload
        inertia = self.inertia_kgm2
        if inertia is None:
            inertia = 0.0 if self.footprint_m is None else (
                self.mass_kg * (self.footprint_m[0] ** 2 + self.footprint_m[1] ** 2) / 12.0)
        return Payload(mass_kg=self.mass_kg, time_s=self.time_s, offset_m=self.offset_m, landing=self.landing,
                       lateral_offset_m=self.lateral_offset_m, inertia_kgm2=inertia)


def _mismatch_model():
    fields = {name: (Pos, Field(1.0, description=f"real {name} / the controller's {name} [-]"))
              for name in list(Robot.model_fields) + list(Motors.model_fields)
              if name not in ("com_offset_m", "com_lateral_offset_m", "preset")}
    fields["com_offset_m"] = (Num, Field(1.0, description="real com_offset_m / the controller's [-]"))
    fields["com_lateral_offset_m"] = (Num, Field(1.0, description="real com_lateral_offset_m / the controller's [-]"))
    return create_model("Mismatch", __base__=Section, __doc__=(
        "The real plant differs from the model the controller believes: each factor scales "
        "one robot or motor parameter of the real plant."), **fields)


Mismatch = _mismatch_model()


class Noise(Section):
    """Gaussian noise on what the controller measures (sampled mode)."""

    x_m: NonNeg = Field(0.0, description="std of measured x [m]")
    y_m: NonNeg = Field(0.0, description="std of measured y [m]")
    theta_rad: NonNeg = Field(0.0, description="std of measured heading [rad]")
    v_m_s: NonNeg = Field(0.0, description="std of measured v [m/s]")
    omega_rad_s: NonNeg = Field(0.0, description="std of measured omega [rad/s]")
    seed: Annotated[int, Strict(), Field(ge=0, le=2**32 - 1)] | None = Field(None, description="noise seed; unset: simulation.seed")


class Encoder(Section):
    """Wheel encoders: v and omega come from count differences (sampled mode)."""

    counts_per_rev: Annotated[int, Strict(), Field(ge=1, le=10**9)] = Field(description="counts per wheel revolution [-]")


class AxisLimits(Section):
    """Limits on one command: linear.x on v_c [m/s, m/s^2], angular.z on omega_c [rad/s, rad/s^2]."""

    max_velocity: Pos | None = Field(None, description="[m/s or rad/s]; unset: no limit")
    max_acceleration: Pos | None = Field(None, description="[m/s^2 or rad/s^2]; unset: no limit (sampled mode only)")


class LinearLimits(Section):
    """Limits on the linear command v_c (ROS's linear.x)."""

    x: AxisLimits = AxisLimits()


class AngularLimits(Section):
    """Limits on the angular command omega_c (ROS's angular.z)."""

    z: AxisLimits = AxisLimits()


class WheelLimits(Section):
    """A limit on each wheel's speed command (omega_R, omega_L)."""

    max_velocity: Pos | None = Field(None, description="wheel speed limit [rad/s]; unset: no limit")


class Limits(Section):
    """Limits on the commands (v_c, omega_c), named as ROS's diff_drive_controller names them."""

    linear: LinearLimits = LinearLimits()
    angular: AngularLimits = AngularLimits()
    wheel: WheelLimits = WheelLimits()


class Disturbances(Section):
    """Payloads, model mismatch, sensor noise, encoders, delay and command limits."""

    payload: list[PayloadEvent] = Field([], description="payload events ([[disturbances.payload]] tables)")
    mismatch: Mismatch = Mismatch()
    noise: Noise | None = None
    encoder: Encoder | None = None
    control_delay_samples: Annotated[int, Strict(), Field(ge=0, le=100_000)] = Field(0, description="whole control samples of delay [-]")
    control_delay_s: Annotated[float, Strict(), Field(ge=0, le=3600)] = Field(0.0, description=(
        "actuation delay, any length: a command acts this long after it is computed, inside the hold where "
        "that falls [s]; instead of control_delay_samples"))
    measurement_delay_s: Annotated[float, Strict(), Field(ge=0, le=3600)] = Field(0.0, description=(
        "measurement latency: the controller sees the state (and encoders) of this long ago [s]"))
    limits: Limits | None = None

    #: the keys of this section named by :attr:`ddmr.sim.disturbances.Disturbances.needs_sampled_mode`
    SAMPLED_ONLY_KEYS: ClassVar[dict[str, str]] = {"noise": "disturbances.noise", "encoder_counts_per_rev": "disturbances.encoder",
                         "delay_samples": "disturbances.control_delay_samples",
                         "delay_s": "disturbances.control_delay_s",
                         "measurement_delay_s": "disturbances.measurement_delay_s",
                         "limits (acceleration)": "disturbances.limits max_acceleration"}

    @model_validator(mode="after")
    def _one_delay(self):
        if self.control_delay_samples and self.control_delay_s:
            raise ValueError(f"give control_delay_samples ({self.control_delay_samples}) or control_delay_s "
                             f"({self.control_delay_s:g} s), not both")
        return self

    def runtime(self, seed: int):
        """The :class:`ddmr.sim.disturbances.Disturbances` this section describes; the noise
        is seeded by ``seed`` (``simulation.seed``) unless it names its own."""
        from ...sim.disturbances import CommandLimits, Disturbances as Runtime, MeasurementNoise
        noise = None
        if self.noise is not None:
            n = self.noise.model_dump()
            noise = MeasurementNoise(**{**n, "seed": seed if n["seed"] is None else n["seed"]})
        limits = None
        if self.limits is not None:
            lim = self.limits
            inf = lambda v: math.inf if v is None else v  # noqa: E731
            limits = CommandLimits(linear_x_max_velocity=inf(lim.linear.x.max_velocity),
                                   linear_x_max_acceleration=inf(lim.linear.x.max_acceleration),
                                   angular_z_max_velocity=inf(lim.angular.z.max_velocity),
                                   angular_z_max_acceleration=inf(lim.angular.z.max_acceleration),
                                   wheel_max_velocity=inf(lim.wheel.max_velocity))
        return Runtime(payloads=tuple(p.payload() for p in self.payload), noise=noise,
                       encoder_counts_per_rev=None if self.encoder is None else self.encoder.counts_per_rev,
                       delay_samples=self.control_delay_samples, limits=limits,
                       delay_s=self.control_delay_s, measurement_delay_s=self.measurement_delay_s)
