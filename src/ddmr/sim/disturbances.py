"""What happens to a run besides the reference: payloads, sensor imperfections, actuation limits.

All of these act in the sampled (digital) controller; payloads act in both modes.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..model.params import Payload, check_number


#: The measured quantities that get noise, in the order of a noise row of the kernels (and
#: of :attr:`MeasurementNoise.std`): the fields of :class:`MeasurementNoise` that name them.
NOISE_FIELDS = ("x_m", "y_m", "theta_rad", "v_m_s", "omega_rad_s")
N_NOISE = len(NOISE_FIELDS)


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class MeasurementNoise:
    """Zero-mean Gaussian noise added to what the controller measures, fresh every sample.

    Attributes
    ----------
    x_m, y_m, theta_rad : float
        Standard deviations of the measured pose [m, m, rad], >= 0.
    v_m_s, omega_rad_s : float
        Standard deviations of the measured body velocities [m/s, rad/s], >= 0.
    seed : int
        Seed of the noise generator, in [0, 2**32 − 1].
    """

    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    v_m_s: float = 0.0
    omega_rad_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in NOISE_FIELDS:
            check_number(self, name, nonneg=True)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**32:
            raise ValueError(f"`seed` must be an integer in [0, 2**32 - 1], got {self.seed!r}.")

    @property
    def std(self) -> tuple[float, ...]:
        return tuple(getattr(self, name) for name in NOISE_FIELDS)


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class CommandLimits:
    """Limits on the kinematic commands ``(v_c, ω_c)``, named as ROS's diff_drive_controller
    names them (``linear.x.max_velocity`` ...), plus a per-wheel speed limit.

    ``math.inf`` (the default) means no limit. The wheel limit scales ``(v_c, ω_c)``
    together, so the commanded curvature is kept.
    """

    linear_x_max_velocity: float = math.inf        # [m/s]
    linear_x_max_acceleration: float = math.inf    # [m/s^2]
    angular_z_max_velocity: float = math.inf       # [rad/s]
    angular_z_max_acceleration: float = math.inf   # [rad/s^2]
    wheel_max_velocity: float = math.inf           # [rad/s]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value) or value <= 0:
                raise ValueError(f"`{f.name}` must be > 0 (inf for none), got {value!r}.")

    @property
    def active(self) -> bool:
        return any(math.isfinite(getattr(self, f.name)) for f in dataclasses.fields(self))

    @property
    def limits_acceleration(self) -> bool:
        return math.isfinite(self.linear_x_max_acceleration) or math.isfinite(self.angular_z_max_acceleration)


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class Disturbances:
    """Everything that perturbs a run.

    Attributes
    ----------
    payloads : tuple of Payload
        Masses put on the chassis during the run (any number, any order).
    noise : MeasurementNoise or None
        Gaussian noise on the measured pose and velocities.
    encoder_counts_per_rev : int or None
        Wheel encoders with this many counts per wheel revolution: the controller's ``v, ω``
        come from count differences over each sample period.
    delay_samples : int
        Whole control samples between computing a command and applying it (0: none);
        until the first command arrives the drives get 0.
    delay_s : float
        Actuation delay [s], any >= 0, added to ``delay_samples``: a command computed at
        ``t_k`` acts from ``t_k + delay`` on, inside the hold where that falls (the plant's
        step there is split).
    measurement_delay_s : float
        Measurement latency [s], any >= 0: the controller at ``t_k`` sees the state of
        ``t_k − delay`` (the initial state before the run's start), its encoders too.
    limits : CommandLimits or None
        Limits on ``(v_c, ω_c)``.
    """

    payloads: tuple[Payload, ...] = ()
    noise: MeasurementNoise | None = None
    encoder_counts_per_rev: int | None = None
    delay_samples: int = 0
    limits: CommandLimits | None = None
    delay_s: float = 0.0
    measurement_delay_s: float = 0.0

    def __post_init__(self) -> None:
        payloads = tuple(self.payloads)
        for p in payloads:
            if not isinstance(p, Payload):
                raise TypeError(f"`payloads` must hold Payload objects, got {p!r}.")
        object.__setattr__(self, "payloads", payloads)
        if self.noise is not None and not isinstance(self.noise, MeasurementNoise):
            raise TypeError(f"`noise` must be MeasurementNoise, got {self.noise!r}.")
        if self.limits is not None and not isinstance(self.limits, CommandLimits):
            raise TypeError(f"`limits` must be CommandLimits, got {self.limits!r}.")
        cpr = self.encoder_counts_per_rev
        if cpr is not None and (isinstance(cpr, bool) or not isinstance(cpr, int) or not 1 <= cpr <= 2**62):
            raise ValueError(f"`encoder_counts_per_rev` must be an integer in [1, 2**62], got {cpr!r}.")
        d = self.delay_samples
        if isinstance(d, bool) or not isinstance(d, int) or d < 0:
            raise ValueError(f"`delay_samples` must be an integer >= 0, got {d!r}.")
        for name in ("delay_s", "measurement_delay_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise ValueError(f"`{name}` must be finite and >= 0 [s], got {v!r}.")

    def timing(self, period_s: float, actuator_delay_s: float = 0.0) -> tuple[int, np.ndarray]:
        """The delays in control periods of ``period_s`` [s]: ``(whole actuation samples,
        [actuation fraction, whole measurement samples, measurement fraction])``, the
        fractions in ``[0, 1)`` (one within 1e-9 of a whole number of periods is that number).
        ``actuator_delay_s`` [s], the actuator's own transport delay
        (``plant.actuator.transport_delay_s``), adds to the actuation delay."""
        def split(periods: float) -> tuple[int, float]:
            whole = math.floor(periods + 1e-9)
            frac = periods - whole
            return int(whole), (0.0 if frac < 1e-9 else frac)
        a_whole, a_frac = split(self.delay_samples + (self.delay_s + actuator_delay_s) / period_s)
        m_whole, m_frac = split(self.measurement_delay_s / period_s)
        return a_whole, np.array([a_frac, float(m_whole), m_frac])

    @property
    def needs_sampled_mode(self) -> list[str]:
        """Names of the settings that only a sampled controller can have."""
        out = []
        if self.noise is not None and any(self.noise.std):
            out.append("noise")
        if self.encoder_counts_per_rev is not None:
            out.append("encoder_counts_per_rev")
        if self.delay_samples:
            out.append("delay_samples")
        if self.delay_s:
            out.append("delay_s")
        if self.measurement_delay_s:
            out.append("measurement_delay_s")
        if self.limits is not None and self.limits.limits_acceleration:
            out.append("limits (acceleration)")
        return out
